"""TRC marker files (OpenSim / Cortex) -> :class:`MarkerData` in SI units.

A TRC file is tab separated:

    line 1  PathFileType  4  (X/Y/Z)  <name>
    line 2  header keys   (DataRate CameraRate NumFrames NumMarkers Units OrigDataRate ...)
    line 3  header values
    line 4  Frame#  Time  <label 1>  ''  ''  <label 2> ...
    line 5  ''  ''  X1 Y1 Z1 X2 ...
    (optional blank line)
    data    frame  time  x1 y1 z1 x2 ...   (an empty cell = marker not seen -> NaN)

Every malformed detail raises :class:`DataError` naming the file, the line (1-based) and, for a
cell, the marker and axis.  Marker coordinates stay in the file's lab axes (the marker map
states which lab axis is forward and which is up); only the length unit is converted to metres.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.errors import DataError

#: Length units understood in marker files, as metres per unit.
LENGTH_UNITS: dict[str, float] = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 0.1}

#: The 99th-percentile absolute marker coordinate (metres) a human gait lab can produce.
#: Above this the file's units are almost surely smaller than declared (e.g. mm labelled m);
#: below ``_MIN_PLAUSIBLE_M`` they are larger than declared (m labelled mm).
_MAX_PLAUSIBLE_M = 50.0
_MIN_PLAUSIBLE_M = 0.05


@dataclass
class MarkerData:
    """Marker trajectories of one trial.

    t:      (N,) frame times, seconds, strictly increasing.
    labels: marker labels, unique, in file order.
    xyz:    (N, M, 3) positions in metres, in the lab axes of the file; NaN = not seen.
    rate:   frame rate, Hz.
    units_in_file: the length unit the file declared ("mm", "m", ...).
    source: path of the file (used in error messages).
    time_regularised: True when the file's rounded time column was replaced by t0 + k / rate
            (see :func:`read_trc`).
    """

    t: np.ndarray
    labels: tuple[str, ...]
    xyz: np.ndarray
    rate: float
    units_in_file: str = "m"
    source: str = "<memory>"
    time_regularised: bool = False
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.labels = tuple(self.labels)
        self.xyz = np.asarray(self.xyz, dtype=float)
        n, m = self.t.shape[0], len(self.labels)
        if self.xyz.shape != (n, m, 3):
            raise DataError(f"{self.source}: marker array shape {self.xyz.shape}, "
                            f"expected {(n, m, 3)} (frames, markers, xyz)")
        dup = sorted({lb for lb in self.labels if self.labels.count(lb) > 1})
        if dup:
            raise DataError(f"{self.source}: duplicated marker labels {dup}")
        if n > 1 and not np.all(np.diff(self.t) > 0):
            k = int(np.flatnonzero(np.diff(self.t) <= 0)[0])
            raise DataError(f"{self.source}: time not strictly increasing at frame {k + 1} "
                            f"({self.t[k]} -> {self.t[k + 1]})")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def has(self, label: str) -> bool:
        return label in self.labels

    def marker(self, label: str) -> np.ndarray:
        """(N, 3) trajectory of one marker; DataError naming the file if the label is absent."""
        try:
            return self.xyz[:, self.labels.index(label), :]
        except ValueError:
            raise DataError(f"{self.source}: no marker {label!r}; markers in the file: "
                            f"{', '.join(self.labels)}") from None

    def take(self, rows) -> "MarkerData":
        """A new MarkerData with the given frame rows (slice, index array or boolean mask)."""
        return MarkerData(t=self.t[rows], labels=self.labels, xyz=self.xyz[rows],
                          rate=self.rate, units_in_file=self.units_in_file, source=self.source,
                          time_regularised=self.time_regularised, meta=dict(self.meta))


def check_units(xyz_m: np.ndarray, declared: str, source: str, *, strict: bool = True) -> None:
    """Flag marker coordinates whose magnitude contradicts the declared unit.

    ``xyz_m`` are already converted to metres with the declared unit.  The 99th percentile of
    the absolute coordinates must lie in [0.05 m, 50 m]: a lab volume is metres wide, so values
    in the hundreds or thousands of "metres" mean millimetres were labelled as metres, and a
    whole trial within 5 cm of the origin means metres were labelled as millimetres.
    ``strict`` -> DataError, otherwise a warning.  Pass ``units=`` to the reader to override.
    """
    finite = np.abs(xyz_m[np.isfinite(xyz_m)])
    if finite.size == 0:
        return
    mag = float(np.percentile(finite, 99))
    msg = None
    if mag > _MAX_PLAUSIBLE_M:
        msg = (f"{source}: marker coordinates reach {mag:.4g} m with declared units "
               f"{declared!r}; that is larger than any gait lab. The file's units are probably "
               f"smaller than declared (e.g. mm labelled m); pass units='mm' to override")
    elif mag < _MIN_PLAUSIBLE_M:
        msg = (f"{source}: all marker coordinates within {mag:.3g} m of the origin with "
               f"declared units {declared!r}; the file's units are probably larger than "
               f"declared (e.g. m labelled mm); pass units='m' to override")
    if msg:
        if strict:
            raise DataError(msg)
        warnings.warn(msg, stacklevel=3)


def unit_scale(unit: str, source: str) -> float:
    """Metres per unit for a length unit name; DataError for an unknown unit."""
    key = unit.strip().lower()
    if key not in LENGTH_UNITS:
        raise DataError(f"{source}: unknown length unit {unit!r}; expected one of "
                        f"{sorted(LENGTH_UNITS)}")
    return LENGTH_UNITS[key]


def _float(text: str, source: str, line: int, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise DataError(f"{source}:{line}: {what}: {text!r} is not a number") from None
    if math.isinf(v):
        raise DataError(f"{source}:{line}: {what}: infinite value {text!r}")
    return v


def read_trc(path, *, units: str | None = None, strict_units: bool = True,
             regularise_time: bool = True) -> MarkerData:
    """Read a TRC marker file into metres.

    units: override the file's ``Units`` (the file value is used when None).
    strict_units: implausible magnitudes for the unit (see :func:`check_units`) raise
        DataError when True, only warn when False.
    regularise_time: TRC writers often round the time column (gait2354: 3 decimals, so a 60 Hz
        trial reads 0.016/0.017 s steps).  When every time stamp is within 10 % of a frame
        interval of ``t0 + k / DataRate`` the column is replaced by that exact grid (and
        ``time_regularised`` is set); a larger deviation is kept as recorded.
    No MODEL.md equation: this is the data entry point.
    """
    p = Path(path)
    src = str(p)
    try:
        text = p.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise DataError(f"{src}: file not found") from None
    except UnicodeDecodeError as e:
        raise DataError(f"{src}: not a text TRC file ({e.reason} at byte {e.start})") from None
    lines = text.splitlines()
    if len(lines) < 5:
        raise DataError(f"{src}: truncated header: {len(lines)} lines, a TRC file needs 5 "
                        f"header lines (PathFileType, keys, values, labels, X/Y/Z) and data")
    if not lines[0].startswith("PathFileType"):
        raise DataError(f"{src}:1: expected 'PathFileType' first, found {lines[0][:40]!r}")
    keys = [k.strip() for k in lines[1].split("\t")]
    vals = [v.strip() for v in lines[2].split("\t")]
    if "DataRate" not in keys:
        raise DataError(f"{src}:2: header keys lack 'DataRate' (found {keys})")
    header = {k: v for k, v in zip(keys, vals) if k}
    for req in ("DataRate", "NumFrames", "NumMarkers", "Units"):
        if req not in header or header[req] == "":
            raise DataError(f"{src}:3: header value {req!r} missing")
    rate = _float(header["DataRate"], src, 3, "DataRate")
    if not rate > 0:
        raise DataError(f"{src}:3: DataRate must be > 0, got {rate}")
    try:
        n_frames = int(float(header["NumFrames"]))
        n_markers = int(float(header["NumMarkers"]))
    except ValueError:
        raise DataError(f"{src}:3: NumFrames/NumMarkers not integers: "
                        f"{header['NumFrames']!r}, {header['NumMarkers']!r}") from None
    declared = header["Units"]
    unit = units if units is not None else declared
    scale = unit_scale(unit, src)

    cells = lines[3].split("\t")
    if len(cells) < 2 or cells[0].strip() != "Frame#" or cells[1].strip() != "Time":
        raise DataError(f"{src}:4: expected 'Frame#<tab>Time<tab>labels...', found "
                        f"{lines[3][:40]!r}")
    labels = [c.strip() for c in cells[2:] if c.strip()]
    if len(labels) != n_markers:
        raise DataError(f"{src}:4: {len(labels)} marker labels but header NumMarkers = "
                        f"{n_markers}")
    dup = sorted({lb for lb in labels if labels.count(lb) > 1})
    if dup:
        raise DataError(f"{src}:4: duplicated marker labels {dup}")
    # the label cells must sit every third column (label, '', '')
    for j, c in enumerate(cells[2:]):
        if c.strip() and j % 3 != 0:
            raise DataError(f"{src}:4: label {c.strip()!r} at column {j + 3} is not aligned "
                            f"with an X/Y/Z triplet (labels expected every 3rd column)")
    axes_cells = [c.strip() for c in lines[4].split("\t")[2:] if c.strip()]
    if len(axes_cells) != 3 * n_markers:
        raise DataError(f"{src}:5: {len(axes_cells)} coordinate headings, expected "
                        f"{3 * n_markers} (X/Y/Z for {n_markers} markers)")

    ncol = 2 + 3 * n_markers
    rows_t, rows_xyz = [], []
    for i in range(5, len(lines)):
        ln = i + 1
        raw = lines[i]
        if not raw.strip():
            continue
        f = raw.split("\t")
        # writers may end rows with a tab; surplus cells must be empty
        if len(f) > ncol:
            extra = [c for c in f[ncol:] if c.strip()]
            if extra:
                raise DataError(f"{src}:{ln}: {len(f)} columns, expected {ncol} "
                                f"(Frame#, Time, 3 x {n_markers} markers)")
            f = f[:ncol]
        if len(f) < ncol:
            raise DataError(f"{src}:{ln}: ragged row: {len(f)} columns, expected {ncol} "
                            f"(Frame#, Time, 3 x {n_markers} markers)")
        _float(f[0], src, ln, "Frame#")
        t = _float(f[1], src, ln, "Time")
        if math.isnan(t):
            raise DataError(f"{src}:{ln}: Time is NaN")
        xyz = np.empty(3 * n_markers)
        for j in range(3 * n_markers):
            c = f[2 + j].strip()
            if c == "":
                xyz[j] = np.nan
            else:
                xyz[j] = _float(c, src, ln, f"marker {labels[j // 3]} {'XYZ'[j % 3]} "
                                             f"(column {3 + j})")
        if rows_t and t <= rows_t[-1]:
            raise DataError(f"{src}:{ln}: time {t} not after the previous frame's "
                            f"{rows_t[-1]} (time must increase strictly)")
        rows_t.append(t)
        rows_xyz.append(xyz)
    if len(rows_t) != n_frames:
        raise DataError(f"{src}: header NumFrames = {n_frames} but {len(rows_t)} data rows "
                        f"were found (truncated or mislabelled file)")
    if n_frames == 0:
        raise DataError(f"{src}: no data rows")
    t = np.asarray(rows_t)
    xyz = np.asarray(rows_xyz).reshape(n_frames, n_markers, 3) * scale
    # a marker seen only as exact zeros is the Cortex/Vicon "missing" convention
    zero = np.all(xyz == 0.0, axis=-1)
    xyz[zero] = np.nan
    check_units(xyz, unit, src, strict=strict_units)
    regular = False
    if regularise_time and n_frames > 1:
        grid = t[0] + np.arange(n_frames) / rate
        if np.max(np.abs(grid - t)) < 0.1 / rate:
            t, regular = grid, True
    return MarkerData(t=t, labels=tuple(labels), xyz=xyz, rate=rate, units_in_file=declared,
                      source=src, time_regularised=regular,
                      meta={"header": header, "zero_as_missing": int(zero.sum())})
