"""`loadcarriage rerun`: the Rerun dashboard of a recording, after the fact (same logging
functions and blueprint as the live Rerun node: loadcarriage_ros/viz/rerun_dashboard.py)."""

from __future__ import annotations

import argparse

HELP = "make the Rerun dashboard (.rrd) of a graph recording (MCAP folder or file)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bag", required=True, metavar="RECORDING",
                   help="recording folder (OUTPUT/recording of `loadcarriage run`) or its .mcap")
    p.add_argument("--output", "-o", required=True, help="the .rrd file to write")


def export(bag, output) -> dict:
    """Write the dashboard of recording ``bag`` to ``output`` (.rrd); returns
    ``{"logged": {topic: messages}, "not_drawn": malformed kinematics frames}``. Raises
    DataError for a recording without the graph's topics, ConfigError for a non-.rrd output."""
    from pathlib import Path
    from ..core.errors import ConfigError, DataError
    from ..io.recording import read_recording
    from ..viz import rerun_dashboard as dash

    out = Path(output)
    if out.suffix != ".rrd":
        raise ConfigError(f"--output {output}: expected a file name ending in .rrd")
    rec_data = read_recording(bag, topics=list(dash.TOPICS))
    if not rec_data.count(dash.T_KINEMATICS):
        raise DataError(f"{bag}: no {dash.T_KINEMATICS} messages: not a recording of the graph "
                        f"(topics found: {sorted(rec_data.counts())})")
    with_pack = rec_data.count(dash.T_PACK_STATE) > 0
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = dash.new_recording()
    rec.save(out, default_blueprint=dash.blueprint(with_pack))
    try:
        logger = dash.log_recording(rec, rec_data.messages, with_pack=with_pack)
    finally:
        rec.flush()
        rec.disconnect()
    return {"logged": dict(logger.logged), "not_drawn": logger.not_drawn}


def run(args: argparse.Namespace) -> int:
    res = export(args.bag, args.output)
    logged = res["logged"]
    total = sum(logged.values())
    print(f"rerun: {total} messages of {len(logged)} topics logged to {args.output} "
          f"(open with `rerun {args.output}`)")
    if res["not_drawn"]:
        print(f"  {res['not_drawn']} kinematics frames not drawn: their arrays do not match "
              "the segment names")
    return 0
