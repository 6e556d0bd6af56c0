"""Generic helpers over rclpy message classes: list the package's own types, fill one with
varied values, turn it into plain Python and compare two of them field by field.

Driven by each class's introspection (``get_fields_and_field_types()``), so they follow the
``.msg`` files without a list to maintain. Used by ``loadcarriage selftest`` and the tests.
"""

from __future__ import annotations

import importlib
import random
import struct
from typing import Any

#: ROS IDL primitive type -> kind used by the generators below.
_INTS = {
    "uint8": (0, 255), "int8": (-128, 127),
    "uint16": (0, 65535), "int16": (-32768, 32767),
    "uint32": (0, 2**32 - 1), "int32": (-(2**31), 2**31 - 1),
    "uint64": (0, 2**64 - 1), "int64": (-(2**63), 2**63 - 1),
}
_FLOATS = {"double", "float"}


def package_message_types() -> dict[str, type]:
    """The package's own message classes, ``{"SegmentKinematics": cls, ...}``, sorted by name."""
    module = importlib.import_module("loadcarriage_ros.msg")
    found = {}
    for name in dir(module):
        obj = getattr(module, name)
        if isinstance(obj, type) and obj.__module__.startswith("loadcarriage_ros.msg._"):
            found[name] = obj
    return dict(sorted(found.items()))


def message_class(type_name: str) -> type:
    """The rclpy class of a type given as ``pkg/Name`` or ``pkg/msg/Name``."""
    parts = type_name.split("/")
    pkg, name = parts[0], parts[-1]
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _split_type(ftype: str) -> tuple[str, bool]:
    """(element type, is_sequence) of an introspection type string."""
    if ftype.startswith("sequence<") and ftype.endswith(">"):
        inner = ftype[len("sequence<"):-1].split(",")[0].strip()
        return inner, True
    if "[" in ftype:  # fixed-size array: "double[3]"
        raise NotImplementedError(f"fixed-size arrays are not used by this package: {ftype}")
    return ftype, False


def _f32(x: float) -> float:
    return struct.unpack("f", struct.pack("f", x))[0]


def _scalar(etype: str, rng: random.Random, fname: str) -> Any:
    if etype in _FLOATS:
        x = rng.choice([rng.uniform(-1e3, 1e3), rng.gauss(0.0, 1.0) * 10 ** rng.randint(-9, 6)])
        return _f32(x) if etype == "float" else x
    if etype == "octet":  # rclpy holds an octet as a 1-byte bytes object
        return bytes([rng.randint(0, 255)])
    if etype in _INTS:
        lo, hi = _INTS[etype]
        return rng.choice([lo, hi, rng.randint(lo, hi)])
    if etype == "boolean":
        return rng.random() < 0.5
    if etype.startswith("string") or etype.startswith("wstring"):
        alphabet = "abcdefghijklmnopqrstuvwxyz_ 0123456789-ÄöΩ"
        return "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 12))) + fname[:3]
    if etype == "char":
        return chr(rng.randint(32, 126))
    return fill_message(message_class(etype), rng)


def fill_message(cls: type, rng: random.Random | None = None, n: int | None = None) -> Any:
    """An instance of ``cls`` with every field set to varied values (sequences of length ``n``,
    random 1..5 when None). Time fields get valid ``nanosec`` (< 1e9). Deterministic per ``rng``."""
    rng = rng or random.Random(0)
    msg = cls()
    length = n if n is not None else rng.randint(1, 5)
    for fname, ftype in cls.get_fields_and_field_types().items():
        etype, is_seq = _split_type(ftype)
        if is_seq:
            value = [_scalar(etype, rng, fname) for _ in range(length)]
        else:
            value = _scalar(etype, rng, fname)
        if fname == "nanosec":
            value = rng.randint(0, 999_999_999)
        setattr(msg, fname, value)
    return msg


def to_plain(msg: Any) -> Any:
    """Plain-Python form of a message: dicts, lists, ints, bools, strings; floats as
    ``float.hex`` strings so the form is exact (and NaN-safe) through JSON."""
    if hasattr(type(msg), "get_fields_and_field_types"):
        return {f: to_plain(getattr(msg, f)) for f in type(msg).get_fields_and_field_types()}
    if isinstance(msg, float):
        return float.hex(msg)
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ("array", "ndarray"):
        return [to_plain(v) for v in msg]
    return msg


def diff_plain(a: Any, b: Any, path: str = "") -> list[str]:
    """Field-by-field differences of two ``to_plain`` forms, as readable lines ([] = equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            sub = f"{path}.{key}" if path else key
            if key not in a or key not in b:
                out.append(f"{sub}: present on one side only")
            else:
                out.extend(diff_plain(a[key], b[key], sub))
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out.extend(diff_plain(x, y, f"{path}[{i}]"))
        return out
    if a != b or type(a) is not type(b):
        return [f"{path}: {a!r} != {b!r}"]
    return []


def diff_messages(a: Any, b: Any) -> list[str]:
    """Field-by-field differences of two messages (bit-exact floats, NaN equal to NaN)."""
    return diff_plain(to_plain(a), to_plain(b))



_CDR_SIZES = {"boolean": 1, "octet": 1, "uint8": 1, "int8": 1, "char": 1, "uint16": 2,
              "int16": 2, "uint32": 4, "int32": 4, "float": 4, "uint64": 8, "int64": 8,
              "double": 8}


def cdr_layout(msg: Any) -> tuple[set[int], int]:
    """(padding byte offsets, total length) of ``msg`` in little-endian CDR with its 4-byte
    encapsulation header: primitives aligned to their size (relative to the end of the header),
    strings and sequences as a uint32 length then the items (strings NUL-terminated)."""
    pad, pos = set(), 0

    def align(n):
        nonlocal pos
        while pos % n:
            pad.add(pos + 4)
            pos += 1

    def value(ftype, v):
        nonlocal pos
        if ftype in _CDR_SIZES:
            align(_CDR_SIZES[ftype])
            pos += _CDR_SIZES[ftype]
        elif ftype == "string":
            align(4)
            pos += 4 + len(v.encode("utf-8")) + 1
        else:
            struct(v)

    def struct(m):
        nonlocal pos
        for fname, ftype in type(m).get_fields_and_field_types().items():
            v = getattr(m, fname)
            if ftype.startswith("sequence<"):
                align(4)
                pos += 4
                for item in v:
                    value(ftype[len("sequence<"):-1], item)
            else:
                value(ftype, v)

    struct(msg)
    return pad, pos + 4


