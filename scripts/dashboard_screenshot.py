#!/usr/bin/env python3
"""Screenshot of the Rerun dashboard without a screen -> docs/figures/dashboard.png.

    .venv/bin/python scripts/dashboard_screenshot.py [--rrd OUT/dashboard.rrd] [--out PNG]
        [--time 3.0] [--port 9897] [--size 1800x1000]

Without --rrd it first runs the main job on the bundled trial (`loadcarriage run --bag
bags/gait2354_walk1 --pack-mass 10 --loop 6` into a temporary folder, ROS_DOMAIN_ID 151 unless
set). The viewer runs headless (`rerun --headless --bind 127.0.0.1`, software Vulkan from
Debian's mesa-vulkan-drivers + libvulkan1, installed with apt-get when missing), is driven by
rerun.experimental.ViewerClient: time set on `mocap_time` and paused, then saved.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def ensure_vulkan() -> None:
    """Debian's software Vulkan (lavapipe): the viewer's GL backend cannot draw the plots."""
    ok = subprocess.run(["dpkg", "-s", "mesa-vulkan-drivers", "libvulkan1"],
                        capture_output=True).returncode == 0
    if ok:
        return
    if shutil.which("apt-get") is None:
        sys.exit("needs Debian's mesa-vulkan-drivers and libvulkan1 (no apt-get here)")
    sudo = [] if os.geteuid() == 0 else ["sudo"]
    subprocess.run(sudo + ["apt-get", "update", "-qq"], check=True)
    subprocess.run(sudo + ["apt-get", "install", "-y", "-qq", "mesa-vulkan-drivers", "libvulkan1"],
                   check=True, env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"})


def rerun_exe() -> list[str]:
    exe = Path(sys.executable).parent / "rerun"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rerun"]


def main_job(out: Path) -> Path:
    env = {**os.environ}
    env.setdefault("ROS_DOMAIN_ID", "151")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # `loadcarriage run ...` through its own module (independent of the other subcommands)
    code = ("import argparse, sys; from loadcarriage_ros.commands import run as r; "
            "p = argparse.ArgumentParser(); r.add_arguments(p); "
            "sys.exit(r.run(p.parse_args(sys.argv[1:])))")
    subprocess.run([sys.executable, "-c", code, "--bag", str(REPO / "bags" / "gait2354_walk1"),
                    "--output", str(out), "--pack-mass", "10", "--loop", "6"],
                   check=True, cwd=REPO, env=env)
    return out / "dashboard.rrd"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rrd", help="dashboard .rrd (default: run the main job first)")
    ap.add_argument("--out", default=str(REPO / "docs" / "figures" / "dashboard.png"))
    ap.add_argument("--time", type=float, default=None,
                    help="mocap_time to show, s (default: 3/4 of the way through)")
    ap.add_argument("--port", type=int, default=9897)
    ap.add_argument("--size", default="1800x1000")
    ap.add_argument("--wait", type=float, default=4.0, help="s to let the viewer draw")
    args = ap.parse_args()
    ensure_vulkan()
    tmp = None
    if args.rrd:
        rrd = Path(args.rrd)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="dashboard_")
        rrd = main_job(Path(tmp.name) / "run")
    t_show = args.time
    if t_show is None:
        from rerun.chunk import RrdReader
        tb = RrdReader(str(rrd)).stream().collect().reader(
            index="mocap_time", contents="/plots/ground/right").to_arrow_table()
        ts = tb.column("mocap_time").cast("int64").to_numpy()
        t_show = float(ts[int(0.75 * (len(ts) - 1))]) * 1e-9
    with socket.socket() as s:
        if s.connect_ex(("127.0.0.1", args.port)) == 0:
            sys.exit(f"port {args.port} is in use (another viewer?): pass --port")
    # own process group: the `rerun` launcher execs/forks the real viewer binary
    viewer = subprocess.Popen(rerun_exe() + ["--headless", "--bind", "127.0.0.1", "--port",
                                             str(args.port), "--window-size", args.size,
                                             str(rrd)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        from rerun.experimental import ViewerClient
        client = None
        deadline = time.monotonic() + 60
        while client is None:
            try:
                client = ViewerClient.connect(f"rerun+http://127.0.0.1:{args.port}/proxy")
            except Exception:
                if time.monotonic() > deadline or viewer.poll() is not None:
                    raise
                time.sleep(0.5)
        time.sleep(2.0)
        client.set_time("mocap_time", duration=t_show, play_state="paused")
        time.sleep(args.wait)
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(out))
        print(f"dashboard at mocap_time {t_show:.3f} s -> {out}")
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(viewer.pid, sig)
            except ProcessLookupError:
                break
            try:
                viewer.wait(timeout=10)
                break
            except subprocess.TimeoutExpired:
                continue
        if tmp is not None:
            tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
