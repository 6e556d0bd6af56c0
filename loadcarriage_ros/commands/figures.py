"""`loadcarriage figures`: PNGs of a sweep in the paper's form (loadcarriage_ros/figures.py)."""

from __future__ import annotations

import argparse

HELP = ("figures of a sweep folder in the paper's form (Figs 5-11, normalised to the gait cycle), "
        "as PNG files")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sweep", required=True, metavar="DIR", help="folder of `loadcarriage sweep`")
    p.add_argument("--output", "-o", required=True, metavar="DIR2", help="folder for the PNGs")
    p.add_argument("--reference", default="1.0:0.05", metavar="K:ZETA",
                   help="loaded set of Figs 5-8 (default 1.0:0.05)")
    p.add_argument("--compare", default="0.4:0.05,0.7:0.05,1.0:0.05", metavar="K:ZETA,...",
                   help="sets of Figs 10-11 (default the paper's 0.4,0.7,1.0 at zeta 0.05)")
    p.add_argument("--prefix", default="report_", help="file name prefix (default report_)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path
    from ..core.errors import ConfigError, DataError
    from ..studies.sweep.figures import make_figures
    from .sweep import parse_pairs

    if not Path(args.sweep).is_dir():
        raise DataError(f"{args.sweep}: no such sweep folder")
    ref = parse_pairs(args.reference, "--reference")
    if len(ref) != 1:
        raise ConfigError(f"--reference {args.reference!r}: expected one K:ZETA")
    compare = parse_pairs(args.compare, "--compare")
    if not compare:
        raise ConfigError("--compare: expected at least one K:ZETA")
    paths = make_figures(args.sweep, args.output, reference=ref[0], compare=compare,
                         prefix=args.prefix)
    print(f"figures: wrote {len(paths)} PNG files to {args.output}: "
          + ", ".join(p.name for p in paths))
    return 0
