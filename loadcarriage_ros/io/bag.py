"""rosbag2 (MCAP) bags of the package's messages, without a ROS installation (rosbags).

The package's own message definitions are registered from the `.msg` files (the repo's `msg/`,
or `share/loadcarriage_ros/msg` of an installed prefix), so bags written here serialize to the
same CDR bytes as rclpy's `serialize_message` (tested in test/test_messages.py).

A segment bag holds one `loadcarriage_ros/msg/SegmentKinematics` per mocap frame on
`SEGMENTS_TOPIC`, with the raw sagittal endpoints; the bag's `metadata.yaml` is written by
rosbags as rosbag2 writes it (storage `mcap`, serialization `cdr`).
"""

from __future__ import annotations

import os
import shutil
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..core.errors import DataError
from ..core.types import SegmentFrames
from .topics import T_SEGMENTS, TOPIC_TYPES, absolute

PACKAGE = "loadcarriage_ros"
SEGMENTS_TOPIC = absolute(T_SEGMENTS)
SEGMENTS_TYPE = TOPIC_TYPES[T_SEGMENTS]


def msg_dir() -> Path:
    """Folder of the package's `.msg` files: the source tree's, else an installed prefix's."""
    here = Path(__file__).resolve().parents[2] / "msg"
    candidates = [here]
    for prefix in [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]:
        if prefix:
            candidates.append(Path(prefix) / "share" / PACKAGE / "msg")
    for cand in candidates:
        if cand.is_dir() and any(cand.glob("*.msg")):
            return cand
    raise DataError(f"message definitions not found in any of {[str(c) for c in candidates]}")


@lru_cache(maxsize=1)
def typestore():
    """A rosbags typestore of ROS 2 Jazzy's standard types plus the package's messages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for path in sorted(msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


def stamp_ns(t: float) -> int:
    """Core seconds -> the absolute stamp in integer ns (io/timebase.py, one time base)."""
    from .timebase import stamp_ns as _stamp_ns
    return _stamp_ns(t)


def frame_message(frames: SegmentFrames, k: int, frame_id: str = "sagittal"):
    """Row k of `frames` as a rosbags SegmentKinematics message (raw endpoints only)."""
    store = typestore()
    Msg = store.types[SEGMENTS_TYPE]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    ns = stamp_ns(frames.t[k])
    prox, dist = frames.proximal[k], frames.distal[k]
    empty = np.zeros(0, dtype=np.float64)
    com = np.full(len(frames.names), np.nan)
    fields = dict(
        header=Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                      frame_id=frame_id),
        frame=k, names=list(frames.names),
        proximal_x=prox[:, 0].copy(), proximal_y=prox[:, 1].copy(),
        distal_x=dist[:, 0].copy(), distal_y=dist[:, 1].copy(),
        com_x=com, com_y=com.copy(), angle=com.copy(),
        com_vx=empty, com_vy=empty, omega=empty, com_ax=empty, com_ay=empty, alpha=empty,
        floor_y=float(frames.floor_y), filtered=False, valid=bool(np.all(np.isfinite(prox)) and
                                                  np.all(np.isfinite(dist))),
        filled=0,
    )
    known = {name for name, _ in Msg.__dataclass_fields__.items()} if hasattr(
        Msg, "__dataclass_fields__") else set(fields)
    return Msg(**{k_: v for k_, v in fields.items() if k_ in known})


def write_segment_bag(frames: SegmentFrames, out_dir: str | Path, *, overwrite: bool = False,
                      custom_data: dict[str, str] | None = None) -> Path:
    """Write `frames` as a rosbag2 MCAP bag folder (with metadata.yaml) on SEGMENTS_TOPIC.

    Written into a temporary sibling folder and renamed at the end, so a failure never leaves
    a partial bag behind.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    out_dir = Path(out_dir)
    if out_dir.exists():
        if not overwrite:
            raise DataError(f"{out_dir}: exists already (pass overwrite to replace it)")
    tmp = out_dir.with_name(out_dir.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    store = typestore()
    try:
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            for key, value in (custom_data or {}).items():
                writer.set_custom_data(key, value)
            conn = writer.add_connection(SEGMENTS_TOPIC, SEGMENTS_TYPE, typestore=store)
            for k in range(len(frames)):
                data = store.serialize_cdr(frame_message(frames, k), SEGMENTS_TYPE)
                writer.write(conn, stamp_ns(frames.t[k]), data)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out_dir.exists():
        shutil.rmtree(out_dir)
    tmp.rename(out_dir)
    # rosbags names the storage file after the temporary folder; give it the bag's name.
    for f in out_dir.glob(tmp.name + "*.mcap"):
        target = out_dir / (out_dir.name + f.name[len(tmp.name):])
        f.rename(target)
        meta = out_dir / "metadata.yaml"
        meta.write_text(meta.read_text().replace(f.name, target.name))
    return out_dir


def read_segment_bag(path: str | Path, topic: str = SEGMENTS_TOPIC) -> SegmentFrames:
    """Read the SegmentKinematics frames of a bag folder (or a bare .mcap file) into SegmentFrames.

    Refuses (DataError naming the file) a missing or corrupt bag, a bag without `topic`, frames
    whose segment names change, and out-of-order or duplicate stamps.
    """
    from rosbags.highlevel import AnyReader

    from .timebase import core_time
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such bag")
    try:
        reader_paths = [path]
        with AnyReader(reader_paths, default_typestore=typestore()) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                topics = sorted({c.topic for c in reader.connections})
                raise DataError(f"{path}: no topic {topic} in the bag (it has {topics})")
            if conns[0].msgtype != SEGMENTS_TYPE:
                raise DataError(f"{path}: topic {topic} has type {conns[0].msgtype}, "
                                f"expected {SEGMENTS_TYPE}")
            t, prox, dist, names, floor = [], [], [], None, 0.0
            for conn, _ts, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if names is None:
                    names = tuple(msg.names)
                    floor = float(msg.floor_y)
                elif tuple(msg.names) != names:
                    raise DataError(f"{path}: frame {msg.frame} changes the segment names")
                t.append(core_time(msg.header.stamp))
                prox.append(np.stack([msg.proximal_x, msg.proximal_y], axis=-1))
                dist.append(np.stack([msg.distal_x, msg.distal_y], axis=-1))
    except DataError:
        raise
    except Exception as exc:  # rosbags/mcap errors on truncated or corrupt files
        raise DataError(f"{path}: cannot read bag: {type(exc).__name__}: {exc}") from exc
    if not t:
        raise DataError(f"{path}: topic {topic} holds no messages")
    t_arr = np.asarray(t)
    if np.any(np.diff(t_arr) <= 0):
        bad = int(np.argmax(np.diff(t_arr) <= 0)) + 1
        raise DataError(f"{path}: frame {bad}: time stamps not strictly increasing")
    return SegmentFrames(t=t_arr, names=names, proximal=np.asarray(prox),
                         distal=np.asarray(dist), floor_y=floor)



#: The first 8 bytes of every MCAP file (MCAP specification, "Magic": 0x89 "MCAP0" CR LF).
MCAP_MAGIC = b"\x89MCAP0\r\n"


def resolve_bag(path: str | Path) -> Path:
    """The bag a user means by ``path``, as the tools that read bags take it.

    * a rosbag2 folder (with ``metadata.yaml``) -> that folder;
    * an ``.mcap`` file inside a rosbag2 folder whose metadata lists it -> the folder (so its
      metadata, e.g. the body mass a converted bag carries, is read too);
    * any other ``.mcap`` file -> the file itself (``ros2 bag play``, Foxglove and the mcap CLI
      all take a bare file);
    * a folder without ``metadata.yaml`` holding exactly one ``.mcap`` -> that file.
    DataError naming the path and what was expected otherwise.
    """
    import yaml

    p = Path(path)
    if not p.exists():
        raise DataError(f"{p}: no such bag (expected a rosbag2 folder or an .mcap file)")
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return p
        mcaps = sorted(p.glob("*.mcap"))
        if len(mcaps) == 1:
            return mcaps[0]
        raise DataError(f"{p}: not a bag: no metadata.yaml and "
                        f"{'no' if not mcaps else len(mcaps)} .mcap files (expected a rosbag2 "
                        f"folder, or one .mcap file)")
    if p.suffix.lower() != ".mcap":
        raise DataError(f"{p}: not a bag: expected a rosbag2 folder or an .mcap file, got a "
                        f"{p.suffix or 'extension-less'} file")
    meta = p.parent / "metadata.yaml"
    if meta.is_file():
        try:
            info = (yaml.safe_load(meta.read_text()) or {}).get(
                "rosbag2_bagfile_information", {}) or {}
        except yaml.YAMLError:
            info = {}
        names = {Path(str(f)).name for f in info.get("relative_file_paths", []) or []}
        if p.name in names:
            return p.parent
    return p


def check_mcap_files(bag: Path) -> None:
    """DataError naming the file when an MCAP file of ``bag`` (a folder's listed files or the
    file itself) is empty or does not start with the MCAP magic (not an MCAP file at all)."""
    import yaml

    bag = Path(bag)
    files = [bag]
    if bag.is_dir():
        try:
            info = (yaml.safe_load((bag / "metadata.yaml").read_text()) or {}).get(
                "rosbag2_bagfile_information", {}) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise DataError(f"{bag / 'metadata.yaml'}: unreadable ({exc})") from None
        rel = info.get("relative_file_paths", []) or []
        files = [bag / str(f) for f in rel] or sorted(bag.glob("*.mcap"))
        if not files:
            raise DataError(f"{bag / 'metadata.yaml'}: lists no storage files "
                            f"(relative_file_paths)")
    for f in files:
        if not f.is_file():
            raise DataError(f"{f}: listed in {bag / 'metadata.yaml'} but missing")
        if f.suffix.lower() != ".mcap":
            continue
        with open(f, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
        if len(head) == 0:
            raise DataError(f"{f}: empty file (expected an MCAP recording)")
        if head != MCAP_MAGIC:
            raise DataError(f"{f}: not an MCAP file: it starts with {head!r}, an MCAP file "
                            f"starts with {MCAP_MAGIC!r} (corrupt, truncated at the start, or "
                            f"another format renamed .mcap)")


def open_replay_bag(path: str | Path, topic: str = SEGMENTS_TOPIC) -> Path:
    """Resolve ``path`` (:func:`resolve_bag`), check its MCAP files and read its segment frames
    once, so a bad bag is refused with what is wrong with it before anything else is asked
    (e.g. the body mass). Returns the resolved bag path."""
    bag = resolve_bag(path)
    check_mcap_files(bag)
    read_segment_bag(bag, topic)
    return bag
