"""`loadcarriage bag`: bag utilities (repair a recording whose writer was killed; info)."""

from __future__ import annotations

import argparse

HELP = "bag utilities: `bag repair` rebuilds the index and metadata.yaml of a killed recording"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="bag_command", metavar="ACTION", required=True)
    r = sub.add_parser("repair", help="recover every complete chunk of a truncated recording")
    r.add_argument("path", help="the recording folder (or its .mcap file)")
    r.add_argument("--output", "-o", help="repaired bag folder (default: PATH_repaired)")
    r.add_argument("--overwrite", action="store_true")
    i = sub.add_parser("info", help="topics and message counts of a bag")
    i.add_argument("path")


def run(args: argparse.Namespace) -> int:
    if args.bag_command == "repair":
        from ..io.repair import repair_recording
        rep = repair_recording(args.path, args.output, overwrite=args.overwrite)
        print(f"bag repair: {rep.total} messages on {len(rep.messages)} topics recovered from "
              f"{rep.source} into {rep.output}"
              + (f" (the file ended early: {rep.error})" if rep.truncated else ""))
        for topic, n in sorted(rep.messages.items()):
            print(f"  {topic}: {n}")
        return 0
    from ..io.recording import read_recording
    rec = read_recording(args.path)
    for topic, n in sorted(rec.counts().items()):
        print(f"{topic}  {rec.types.get(topic, '?')}  {n}")
    return 0
