"""The load-carriage rig's CSV format (docs/identify.md): reader, checks and writer (no rclpy).

One row per sample: ``time`` (s, strictly increasing within a test), ``acc_mannequin`` and
``acc_pack`` (m/s^2, vertical, up positive), ``force_load_cell`` (N), optional ``test`` (the
test id; rows of a test together and in time order) and ``disp_rel`` (m, the pack's slide on
the mannequin); other columns are ignored, '#' lines are comments. Read by
``loadcarriage identify`` (studies/identify/fit.py), written by ``loadcarriage rig-sim``
(studies/identify/rig_sim.py). Bad data raise DataError naming the file, test, line and problem
(missing columns, non-numbers/NaN, non-monotonic time, saturated or dead channels).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.errors import DataError

REQUIRED = ("time", "acc_mannequin", "acc_pack", "force_load_cell")
OPTIONAL = ("test", "disp_rel")
CHANNELS = ("acc_mannequin", "acc_pack", "force_load_cell", "disp_rel")
#: columns written by :func:`write_rig_csv`, in this order
COLUMNS = ("time", "test", "acc_mannequin", "acc_pack", "force_load_cell", "disp_rel")
SAT_MIN_SAMPLES = 5       #: a rail value held by >= 5 samples (and >= 0.5 % of a test) = saturation


@dataclass
class RigTest:
    """One rig test: times (s, strictly increasing) and channels (``CHANNELS``; disp_rel may be
    None), ``source`` = file, ``name`` = test id (prefixed by the file stem when several files)."""

    name: str
    source: str
    t: np.ndarray
    acc_mannequin: np.ndarray
    acc_pack: np.ndarray
    force_load_cell: np.ndarray
    disp_rel: np.ndarray | None = None

    def channels(self) -> dict[str, np.ndarray]:
        out = {c: getattr(self, c) for c in CHANNELS}
        return {k: v for k, v in out.items() if v is not None}


def read_rig_csv(path: str | Path) -> list[RigTest]:
    """Read and validate a rig CSV (docs/identify.md): header with ``REQUIRED`` columns (any
    order; ``test`` and ``disp_rel`` optional, other columns ignored), '#' comment lines, one row
    per sample, rows of a test in time order.  Raises DataError naming the file, test, line and
    problem for: missing columns, non-numbers/NaN, non-monotonic time, saturated channels."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise DataError(f"{path}: cannot read rig file: {e}") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise DataError(f"{path}: empty rig file (no header line)")
    hline, header = lines[0]
    cols = [c.strip() for c in next(csv.reader([header]))]
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        raise DataError(f"{path}: line {hline}: missing column(s) {missing}; found {cols} "
                        f"(required {list(REQUIRED)}, optional {list(OPTIONAL)})")
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise DataError(f"{path}: line {hline}: duplicated column(s) {dup}")
    idx = {c: cols.index(c) for c in REQUIRED + OPTIONAL if c in cols}
    numeric = [c for c in ("time",) + CHANNELS if c in idx]
    rows: dict[str, dict[str, list]] = {}
    for lineno, ln in lines[1:]:
        rec = next(csv.reader([ln]))
        if len(rec) < len(cols):
            raise DataError(f"{path}: line {lineno}: {len(rec)} fields, expected {len(cols)}")
        tid = rec[idx["test"]].strip() if "test" in idx else "1"
        if not tid:
            raise DataError(f"{path}: line {lineno}: empty test id")
        d = rows.setdefault(tid, {c: [] for c in numeric} | {"_line": []})
        for c in numeric:
            s = rec[idx[c]].strip()
            try:
                v = float(s)
            except ValueError:
                raise DataError(f"{path}: line {lineno}: column {c}: {s!r} is not a number") from None
            if not math.isfinite(v):
                raise DataError(f"{path}: line {lineno}: column {c}: non-finite value {s!r} "
                                "(gaps must be cut out of the test, not left as NaN)")
            d[c].append(v)
        d["_line"].append(lineno)
    if not rows:
        raise DataError(f"{path}: no data rows after the header")
    tests = []
    for tid, d in rows.items():
        t = np.array(d["time"])
        if t.size < 16:
            raise DataError(f"{path}: test {tid}: only {t.size} samples; too short to analyse")
        dt = np.diff(t)
        if not np.all(dt > 0):
            k = int(np.flatnonzero(~(dt > 0))[0]) + 1
            raise DataError(f"{path}: test {tid}: time is not strictly increasing at line "
                            f"{d['_line'][k]} ({t[k - 1]} -> {t[k]} s)")
        ch = {c: np.array(d[c]) for c in CHANNELS if c in d}
        tests.append(RigTest(name=tid, source=str(path), t=t, disp_rel=ch.get("disp_rel"),
                             **{c: ch[c] for c in CHANNELS[:3]}))
    _check_saturation(path, tests)
    return tests


def _check_saturation(path: Path, tests: list[RigTest]) -> None:
    """A channel of a test is saturated when its extreme value in that test (a rail) is held by
    >= SAT_MIN_SAMPLES samples and >= 0.5 % of the test's samples (noisy, unclipped data never
    repeats its extreme exactly); a channel constant over the file is a dead sensor."""
    for c in CHANNELS:
        vals = [getattr(t, c) for t in tests if getattr(t, c) is not None]
        if not vals:
            continue
        allv = np.concatenate(vals)
        if float(np.ptp(allv)) == 0.0:
            raise DataError(f"{path}: channel {c} is constant ({allv[0]}): sensor dead or "
                            "disconnected")
        for tst in tests:
            x = getattr(tst, c)
            if x is None:
                continue
            span = float(np.ptp(x))
            for rail, side in ((x.max(), "upper"), (x.min(), "lower")):
                n = int(np.count_nonzero(np.abs(x - rail) <= 1e-9 * span))
                if span > 0 and n >= SAT_MIN_SAMPLES and n >= 0.005 * x.size:
                    raise DataError(
                        f"{path}: test {tst.name}: channel {c} saturated: {n} samples sit at the "
                        f"{side} rail {rail:g} (flat-topped signal); the test cannot be used")


def read_rig_files(paths: Sequence[str | Path]) -> list[RigTest]:
    """Read several rig files; test names get the file stem as prefix when there are several."""
    if not paths:
        raise DataError("no rig file given")
    out = []
    for p in paths:
        ts = read_rig_csv(p)
        if len(paths) > 1:
            for t in ts:
                t.name = f"{Path(p).stem}:{t.name}"
        out.extend(ts)
    names = [t.name for t in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise DataError(f"rig files {list(map(str, paths))}: duplicated test ids {dup}")
    return out


def write_rig_csv(path: str | Path, records: Sequence, header: str = "") -> Path:
    """Write records in the documented rig CSV format (``COLUMNS``; comment lines start with #).
    A record has ``name``, ``t`` and the :data:`CHANNELS` arrays (``disp_rel`` may be None):
    a :class:`RigTest`, or the simulator's ``RigTestRecord`` (studies/identify/rig_sim.py)."""
    path = Path(path)
    disp = all(r.disp_rel is not None for r in records)
    cols = [c for c in COLUMNS if disp or c != "disp_rel"]
    lines = [f"# {ln}" for ln in header.splitlines() if ln.strip()]
    lines.append("# units: time s, acc m/s^2 (gravity removed, up +), force N, disp m (pack - "
                 "mannequin, up +)")
    lines.append(",".join(cols))
    for r in records:
        chans = [r.acc_mannequin, r.acc_pack, r.force_load_cell] + ([r.disp_rel] if disp else [])
        for k in range(len(r.t)):
            vals = [f"{r.t[k]:.6f}", r.name] + [f"{c[k]:.7g}" for c in chans]
            lines.append(",".join(vals))
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


__all__ = ["REQUIRED", "OPTIONAL", "CHANNELS", "COLUMNS", "RigTest", "read_rig_csv",
           "read_rig_files", "write_rig_csv"]
