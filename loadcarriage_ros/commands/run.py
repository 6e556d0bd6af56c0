"""`loadcarriage run`: the whole node graph on a bag (or live mocap), recorded to MCAP."""

from __future__ import annotations

import argparse

HELP = "run the node graph on a bag or live mocap; write the MCAP recording and summary.json"


#: exit codes of `loadcarriage run` (also in the README): 0 = complete run, 1 = messages lost,
#: a timeout or an unreadable recording, 2 = bad input (config, bag, options; the CLI's
#: usage/config error), 3 = the graph ran but no frame had valid joint loads (reason printed)
EXIT_OK, EXIT_INCOMPLETE, EXIT_NO_VALID_FRAMES = 0, 1, 3


def _n(v, unit: str = "N") -> str:
    """A peak for the printout: 'n/a' when no frame had a finite value."""
    return "n/a" if v is None else f"{v:.1f} {unit}"


def _output_folder(args) -> str:
    """The output folder: given, or (live) a new timestamped one; refuse one holding a
    recording unless --overwrite (a lab session must never silently replace the last one)."""
    import time
    from pathlib import Path
    from ..core.errors import ConfigError
    if args.output is None:
        if not args.live:
            raise ConfigError("run --bag: give --output FOLDER")
        base = Path("runs") / time.strftime("live-%Y%m%d-%H%M%S", time.gmtime())
        out, n = base, 1
        while out.exists():
            n += 1
            out = base.with_name(f"{base.name}-{n}")
        return str(out)
    rec = Path(args.output) / "recording"
    if rec.exists() and any(rec.iterdir()) and not args.overwrite:
        raise ConfigError(f"{args.output}: holds a recording already ({rec}); pass --overwrite "
                          "to replace it, or choose another --output")
    return args.output


def section_key_value(text: str):
    """argparse type of ``--set SECTION.KEY=VALUE``: (section, key, YAML-read value)."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise argparse.ArgumentTypeError(f"{text!r}: expected SECTION.KEY=VALUE")
    key, value = text.split("=", 1)
    sec, name = key.split(".", 1)
    import yaml
    return sec, name, yaml.safe_load(value)


def set_overrides(items) -> dict:
    """{section: {key: value}} of the parsed ``--set`` items (later items win)."""
    overrides: dict = {}
    for sec, key, value in items:
        overrides.setdefault(sec, {})[key] = value
    return overrides


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--bag", help="segment bag to replay (from `loadcarriage convert`)")
    src.add_argument("--live", metavar="CONFIG", help="live mocap config YAML (PoseStamped topics)")
    p.add_argument("--output", "-o", default=None,
                   help="output folder (recording/, summary.json); required with --bag; "
                        "--live defaults to runs/live-YYYYMMDD-HHMMSS (UTC)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the recording an existing output folder holds (refused "
                        "otherwise, as `ros2 bag record` refuses an existing folder)")
    p.add_argument("--mass", type=float, help="body mass, kg (default: from the bag)")
    p.add_argument("--pack-mass", type=float, help="backpack mass, kg (default: config/pack.yaml)")
    p.add_argument("--pack-config", help="pack YAML (default: config/pack.yaml)")
    p.add_argument("--no-pack", action="store_true", help="walk unloaded (no pack node)")
    p.add_argument("--loop", type=int, default=1,
                   help="replay one gait cycle of the bag N times, seamlessly (default 1: the bag as is)")
    p.add_argument("--speed", type=float, default=0.0,
                   help="replay speed: 1 = real time, 0 = as fast as the graph goes (default 0)")
    p.add_argument("--processes", action="store_true", help="each node in its own process")
    p.add_argument("--config", help="pipeline YAML (default config/pipeline.yaml)")
    p.add_argument("--set", type=section_key_value, action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a pipeline parameter, e.g. --set kinematics.lag_frames=20")
    p.add_argument("--timeout", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--window", type=int, default=48,
                   help="replay: frames in flight before the source waits for their joint loads")
    p.add_argument("--max-rate", type=float, default=125.0, metavar="HZ",
                   help="live: the highest rate processed; a faster camera stream is "
                        "decimated by the smallest integer factor that reaches it, the dropped "
                        "frames counted (default 125: 1 kHz -> every 8th frame; 0: never)")
    p.add_argument("--max-backlog", type=float, default=2.0, metavar="S",
                   help="live: seconds beyond the algorithmic lag a frame may wait for its "
                        "joint loads before the source sheds new frames, counted (default 2; "
                        "0: never shed)")
    p.add_argument("--end-timeout", type=float, default=10.0,
                   help="seconds without progress after an upstream's end before a node counts "
                        "the missing messages and finishes (default 10)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID of the graph (default: the environment's)")
    p.add_argument("--params-file", action="append", default=[], metavar="YAML",
                   help="ROS params file (ros__parameters per node name, /** for all); same as "
                        "--ros-args --params-file YAML. Any --ros-args ... at the end (remaps, "
                        "-r __ns:=/subject1, -p node:name:=value) go to every node")
    p.add_argument("--no-rerun", action="store_true", help="no Rerun dashboard")
    p.add_argument("--no-tf", action="store_true",
                   help="no /tf, MarkerArray and foot wrenches (the viz node)")
    p.add_argument("--rerun", choices=("save", "spawn", "serve"), default="save",
                   help="Rerun sink: save OUTPUT/dashboard.rrd (default), spawn a local viewer, "
                        "or serve the web viewer (both also save the .rrd); the viewer keeps "
                        "running after the run and the next run reuses it")
    p.add_argument("--rerun-bind", default="127.0.0.1", metavar="ADDR",
                   help="spawn/serve: the viewer's bind address (default 127.0.0.1, this "
                        "machine only; 0.0.0.0 opts in to other machines of the lab network)")
    p.add_argument("--rerun-port", type=int, default=9876,
                   help="spawn/serve: the viewer's gRPC port (default 9876)")
    p.add_argument("--rerun-web-port", type=int, default=9090,
                   help="serve: the web viewer's HTTP port (default 9090)")


def _ros_args(args: argparse.Namespace) -> list[str]:
    from pathlib import Path
    from ..core.errors import ConfigError
    out: list[str] = []
    for f in args.params_file:
        if not Path(f).is_file():
            raise ConfigError(f"--params-file {f}: file not found")
        out += ["--params-file", str(Path(f).resolve())]
    return out + list(getattr(args, "ros_args", []) or [])


def run(args: argparse.Namespace) -> int:
    import json
    from ..core.errors import ConfigError, DataError
    from ..ros.graph import GraphSpec, run_in_process, run_processes
    from ..ros.summary import summarize

    if args.loop < 1:
        raise ConfigError(f"--loop {args.loop}: expected an integer >= 1")
    if args.window < 1 or not args.end_timeout > 0:
        raise ConfigError(f"--window {args.window} / --end-timeout {args.end_timeout}: expected "
                          "an integer >= 1 and seconds > 0")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise ConfigError(f"--domain-id {args.domain_id}: expected 0..232")
    for name in ("rerun_port", "rerun_web_port"):
        if not 1 <= getattr(args, name) <= 65535:
            raise ConfigError(f"--{name.replace('_', '-')} {getattr(args, name)}: expected a "
                              "TCP port 1..65535")
    if args.speed < 0:
        raise ConfigError(f"--speed {args.speed}: expected 0 (as fast as possible) or > 0")
    if args.max_rate < 0 or args.max_backlog < 0:
        raise ConfigError(f"--max-rate {args.max_rate}, --max-backlog {args.max_backlog}: "
                          "expected >= 0 (0: off)")
    if args.live and args.loop != 1:
        raise ConfigError("--loop replays a bag; it does not apply to --live")
    args.output = _output_folder(args)
    overrides = set_overrides(args.set)
    if args.bag:        # a folder or an .mcap file; a broken bag is refused saying what is wrong
        from ..io.bag import open_replay_bag
        args.bag = str(open_replay_bag(args.bag))
    spec = GraphSpec(output=args.output, bag=args.bag, live=args.live, body_mass=args.mass,
                     pipeline_config=args.config, overrides=overrides, pack=not args.no_pack,
                     pack_config=args.pack_config, pack_mass=args.pack_mass, loop=args.loop,
                     speed=args.speed, rerun=not args.no_rerun, rerun_sink=args.rerun,
                     window=args.window, end_timeout=args.end_timeout, domain_id=args.domain_id,
                     ros_args=_ros_args(args), tf=not args.no_tf,
                     rerun_bind=args.rerun_bind, rerun_port=args.rerun_port,
                     rerun_web_port=args.rerun_web_port, max_rate_hz=args.max_rate,
                     max_backlog_s=args.max_backlog)
    result = (run_processes if args.processes else run_in_process)(spec, timeout=args.timeout)
    try:
        s = summarize(args.output, result)
    except DataError as exc:
        from pathlib import Path
        Path(args.output, "summary.json").write_text(json.dumps(
            {"run": result.get("info", {}), "nodes": result.get("nodes", {}),
             "recording_error": str(exc)}, indent=1, default=str))
        print(f"run: the recording is not readable ({exc}); the recorder was probably killed: "
              f"recover it with `loadcarriage bag repair {args.output}/recording`")
        return 1
    info = s["run"]
    from ..io.topics import NS
    ns = (info.get("namespace") or NS).rstrip("/")
    if s.get("no_valid_frames"):
        print(f"run: {s['no_valid_frames']}; summary {args.output}/summary.json")
        return EXIT_NO_VALID_FRAMES
    print(f"run: {s['messages'].get(f'{ns}/segments', {}).get('recorded', 0)} frames "
          f"through the graph ({info.get('mode')}) in {info.get('wall_s', 0):.1f} s "
          f"({info.get('realtime_factor', 0):.1f}x real time); recording {s['recording']}")
    for c in s["energetics"]["cycles"]:
        print(f"  gait cycle {c['cycle']}: {c['start_s']:.3f}-{c['end_s']:.3f} s, "
              f"MEE {c['mee_total_j']:.1f} J")
    if "pack" in s:
        p = s["pack"]
        print(f"  over the {s['peaks_over']}:")
        print(f"  peak strap forces: shoulder normal {_n(p['peak_shoulder_normal_n'])}, "
              f"tangential {_n(p['peak_shoulder_tangential_n'])}; hip belt normal "
              f"{_n(p['peak_hip_normal_n'])}, tangential {_n(p['peak_hip_tangential_n'])}")
    for foot, g in s["ground"].items():
        print(f"  peak ground force {foot}: vertical {_n(g['peak_vertical_n'])}, "
              f"fore-aft {_n(g['peak_fore_aft_n'])}")
    lost = sum(sum(d.values()) for d in s["dropped"].values())
    print(f"  messages complete: {s['complete']}; dropped: {lost}; rejected frames: "
          f"{json.dumps(s['rejected_frames'])}; summary {args.output}/summary.json")
    from pathlib import Path
    from ..ros.graph import RRD_NAME
    rrd = Path(args.output) / RRD_NAME
    if rrd.exists():
        print(f"  Rerun dashboard: {rrd} (open with `.venv/bin/rerun {rrd}`)")
    viewer = s["nodes"].get("rerun", {})
    if viewer.get("viewer_pid"):
        print(f"  Rerun viewer PID {viewer['viewer_pid']} ({viewer.get('dashboard')}) keeps "
              f"running; the next run reuses it; stop it with `kill {viewer['viewer_pid']}`")
    if info.get("interrupted"):
        print("  (stopped before the end of the data; the recording is complete up to there)")
    return EXIT_OK if s["complete"] and not info.get("timed_out") else EXIT_INCOMPLETE
