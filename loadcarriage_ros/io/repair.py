"""Recover a recording whose writer died (SIGKILL, power loss): ``loadcarriage bag repair``.

An MCAP written by the recorder is a sequence of records: schemas and channels first, then
chunks of messages (closed at least every ``flush_period`` seconds by the recorder), and at the
end the summary, the index and the footer; rosbag2's ``metadata.yaml`` is written at close. A
killed writer leaves the records up to its last complete chunk and no index or metadata.yaml.
Repair reads the records sequentially (no index needed) up to the first incomplete one, and
writes a new bag folder with the same topics, types, QoS and messages, indexed, with
metadata.yaml. Nothing readable is dropped; what was lost is the unwritten tail.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from ..core.errors import DataError
from .bag import typestore


@dataclass
class RepairReport:
    source: Path
    output: Path
    messages: dict[str, int]
    truncated: bool
    error: str | None

    @property
    def total(self) -> int:
        return sum(self.messages.values())


def _mcap_in(path: Path) -> Path:
    if path.is_file():
        return path
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise DataError(f"{path}: no .mcap file to repair")
    if len(files) > 1:
        raise DataError(f"{path}: {len(files)} .mcap files; repair one at a time")
    return files[0]


def repair_recording(path: str | Path, output: str | Path | None = None,
                     *, overwrite: bool = False) -> RepairReport:
    """Rebuild an indexed bag folder with metadata.yaml from a (possibly truncated) MCAP."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    src = _mcap_in(Path(path))
    out = Path(output) if output is not None else src.parent.with_name(src.parent.name +
                                                                        "_repaired")
    if out.exists():
        if not overwrite:
            raise DataError(f"{out}: exists already (pass --overwrite)")
        shutil.rmtree(out)
    store = typestore()
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str, str]] = {}
    conns: dict[int, object] = {}
    counts: dict[str, int] = {}
    truncated, error = False, None
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        with open(src, "rb") as f:
            reader = StreamReader(f, skip_magic=False)
            try:
                for rec in reader.records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec.name
                    elif isinstance(rec, Channel):
                        qos = rec.metadata.get("offered_qos_profiles", "")
                        channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""), qos)
                    elif isinstance(rec, Message):
                        if rec.channel_id not in conns:
                            topic, msgtype, _qos = channels[rec.channel_id]
                            try:
                                conns[rec.channel_id] = writer.add_connection(
                                    topic, msgtype, typestore=store)
                            except Exception as exc:
                                raise DataError(f"{src}: topic {topic}: type {msgtype!r} is "
                                                f"not known: {exc}") from None
                            counts[topic] = 0
                        writer.write(conns[rec.channel_id], rec.log_time, rec.data)
                        counts[channels[rec.channel_id][0]] += 1
            except (McapError, EOFError, ValueError, KeyError) as exc:
                truncated, error = True, f"{type(exc).__name__}: {exc}"
    except BaseException:
        writer.close()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    writer.close()
    tmp.rename(out)
    for f in out.glob(tmp.name + "*.mcap"):
        target = out / (out.name + f.name[len(tmp.name):])
        f.rename(target)
        meta = out / "metadata.yaml"
        meta.write_text(meta.read_text().replace(f.name, target.name))
    return RepairReport(source=src, output=out, messages=counts, truncated=truncated,
                        error=error)
