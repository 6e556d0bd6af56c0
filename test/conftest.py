"""Shared test set-up: ROS environment defaults, the repo paths and the `ros` fixture.

Tests that need rclpy and the built messages take the ``ros`` fixture (or call ``require_ros()``).
Outside the project venv they are skipped with the reason; under ``make test``
(LOADCARRIAGE_REQUIRE_ROS=1) a missing rclpy or message build is an error instead.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MSG_DIR = REPO / "msg"
SHARED_DATA = REPO.parent / "shared" / "data"

# Keep DDS on this machine and off the default domain, unless the caller chose (the Makefile does).
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "42")


def require_ros() -> None:
    """Skip (or fail, under LOADCARRIAGE_REQUIRE_ROS=1) unless rclpy and loadcarriage_ros.msg import."""
    try:
        import rclpy  # noqa: F401
        import loadcarriage_ros.msg  # noqa: F401
    except Exception as exc:  # ImportError, or a typesupport library that fails to load
        reason = (f"rclpy / loadcarriage_ros.msg not importable ({type(exc).__name__}: {exc}); "
                  "run the tests with `make test` (project venv with ROS 2 Jazzy and the messages)")
        if os.environ.get("LOADCARRIAGE_REQUIRE_ROS") == "1":
            pytest.fail(reason, pytrace=False)
        pytest.skip(reason)


@pytest.fixture(scope="session")
def ros() -> None:
    """Require rclpy and the package's generated messages (see require_ros)."""
    require_ros()


@pytest.fixture
def shared_data_dir() -> Path:
    """../shared/data next to the repo, or skip when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"../shared/data not found: {SHARED_DATA}")
    return SHARED_DATA


_GAIT2354_CACHE: dict = {}


def gait2354_frames():
    """The gait2354 walking trial as SegmentFrames (TRC + static trial + the shipped marker map,
    CAST knees and ankles), read once per session; skips when ../shared/data is absent."""
    data = SHARED_DATA / "gait2354"
    if not (data / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {data}")
    if "frames" not in _GAIT2354_CACHE:
        from loadcarriage_ros.io.segments import markers_to_segments
        from loadcarriage_ros.io.trc import read_trc
        _GAIT2354_CACHE["frames"] = markers_to_segments(
            read_trc(data / "subject01_walk1.trc"), REPO / "config" / "markers_gait2354.yaml",
            read_trc(data / "subject01_static.trc"))
    return _GAIT2354_CACHE["frames"]
