"""OpenSim storage files (.mot / .sto) and the force-plate type shared with C3D.

Format (OpenSim 4): header lines (``name``, ``version=1``, ``nRows=``, ``nColumns=``,
``inDegrees=yes|no``, anything else) up to a line ``endheader``; then one line of column labels
(the first is ``time``) and ``nRows`` lines of ``nColumns`` numbers, tab or space separated.

``inDegrees=yes`` is honoured: rotational coordinates are converted to radians.  A file says
nothing about which columns are rotations (a GRF .mot carries ``inDegrees=yes`` over forces),
so :func:`read_mot` converts a column only if its name does not look like a translation, force,
moment, torque, point or speed of translation (see :data:`NON_ANGLE_PATTERNS`) unless the
caller lists ``angle_columns``; the converted ones are listed in ``OpenSimTable.converted``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.errors import DataError

#: Column-name patterns that are never angles (regular expressions, case-insensitive).
NON_ANGLE_PATTERNS: tuple[str, ...] = (
    r"^time$", r"_t[xyz]$", r"_t[xyz]_", r"force", r"torque", r"moment", r"_p[xyz]$",
    r"_v[xyz]$", r"^ground_", r"_speed$", r"_u$", r"activation", r"length",
)


@dataclass
class OpenSimTable:
    """A .mot/.sto table: ``time`` (N,), ``columns`` (labels after time), ``data`` (N, C).

    ``in_degrees`` is the file's flag; ``converted`` the columns turned into radians.
    ``table["name"]`` gives one column; KeyError names the file and the available labels.
    """

    time: np.ndarray
    columns: tuple[str, ...]
    data: np.ndarray
    in_degrees: bool
    converted: tuple[str, ...] = ()
    header: dict = field(default_factory=dict)
    source: str = "<memory>"

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise DataError(f"{self.source}: no column {name!r}; columns: "
                            f"{', '.join(self.columns)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __len__(self) -> int:
        return int(self.time.shape[0])


def _is_angle(name: str) -> bool:
    return not any(re.search(p, name, re.IGNORECASE) for p in NON_ANGLE_PATTERNS)


def read_sto(path, *, angle_columns=None, to_radians: bool = True) -> OpenSimTable:
    """Read an OpenSim .sto/.mot table; DataError naming file, line and column on any defect.

    angle_columns: the columns that are rotations (converted to radians when the file says
        ``inDegrees=yes``); None = every column not matching :data:`NON_ANGLE_PATTERNS`.
    to_radians: False keeps the file's values untouched.
    """
    p = Path(path)
    src = str(p)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise DataError(f"{src}: file not found") from None
    except UnicodeDecodeError as e:
        raise DataError(f"{src}: not a text OpenSim file ({e.reason})") from None
    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise DataError(f"{src}: no 'endheader' line; not an OpenSim .mot/.sto file or the "
                        f"header is truncated")
    header: dict[str, str] = {}
    for ln in lines[:end]:
        if "=" in ln:
            k, v = ln.split("=", 1)
            header[k.strip()] = v.strip()
    if end + 1 >= len(lines):
        raise DataError(f"{src}:{end + 2}: column labels missing after 'endheader'")
    lab_line = end + 1
    labels = lines[lab_line].split("\t") if "\t" in lines[lab_line] else lines[lab_line].split()
    labels = [c.strip() for c in labels]
    while labels and labels[-1] == "":
        labels.pop()
    if not labels or labels[0].lower() != "time":
        raise DataError(f"{src}:{lab_line + 1}: first column label must be 'time', found "
                        f"{labels[:1]}")
    if any(lb == "" for lb in labels):
        raise DataError(f"{src}:{lab_line + 1}: empty column label at column "
                        f"{labels.index('') + 1}")
    dup = sorted({lb for lb in labels if labels.count(lb) > 1})
    if dup:
        raise DataError(f"{src}:{lab_line + 1}: duplicated column labels {dup}")
    ncol = len(labels)
    if "nColumns" in header:
        try:
            hc = int(header["nColumns"])
        except ValueError:
            raise DataError(f"{src}: header nColumns={header['nColumns']!r} not an integer") \
                from None
        if hc != ncol:
            raise DataError(f"{src}:{lab_line + 1}: {ncol} column labels but header "
                            f"nColumns={hc}")
    rows = []
    for i in range(lab_line + 1, len(lines)):
        raw = lines[i]
        if not raw.strip():
            continue
        cells = raw.split()
        if len(cells) != ncol:
            raise DataError(f"{src}:{i + 1}: ragged row: {len(cells)} values, expected {ncol}")
        row = []
        for j, c in enumerate(cells):
            try:
                v = float(c)
            except ValueError:
                raise DataError(f"{src}:{i + 1}: column {j + 1} ({labels[j]}): {c!r} is not a "
                                f"number") from None
            if math.isnan(v) and j == 0:
                raise DataError(f"{src}:{i + 1}: time is NaN")
            row.append(v)
        if rows and row[0] <= rows[-1][0]:
            raise DataError(f"{src}:{i + 1}: time {row[0]} not after the previous row's "
                            f"{rows[-1][0]} (time must increase strictly)")
        rows.append(row)
    if not rows:
        raise DataError(f"{src}: no data rows after the column labels")
    if "nRows" in header:
        try:
            hr = int(header["nRows"])
        except ValueError:
            raise DataError(f"{src}: header nRows={header['nRows']!r} not an integer") from None
        if hr != len(rows):
            raise DataError(f"{src}: header nRows={hr} but {len(rows)} data rows were found "
                            f"(truncated file?)")
    arr = np.asarray(rows, dtype=float)
    in_deg = header.get("inDegrees", "no").strip().lower() in ("yes", "true", "1")
    cols = tuple(labels[1:])
    data = arr[:, 1:].copy()
    converted: list[str] = []
    if in_deg and to_radians:
        if angle_columns is None:
            pick = [c for c in cols if _is_angle(c)]
        else:
            missing = [c for c in angle_columns if c not in cols]
            if missing:
                raise DataError(f"{src}: angle_columns {missing} not in the file")
            pick = list(angle_columns)
        for c in pick:
            data[:, cols.index(c)] = np.deg2rad(data[:, cols.index(c)])
        converted = pick
    return OpenSimTable(time=arr[:, 0], columns=cols, data=data, in_degrees=in_deg,
                        converted=tuple(converted), header=header, source=src)


def read_mot(path, **kw) -> OpenSimTable:
    """Read an OpenSim .mot file (same format as .sto; see :func:`read_sto`)."""
    return read_sto(path, **kw)


@dataclass
class ForcePlateData:
    """Ground reaction per plate or per foot, 3-D, in the lab axes of its source.

    t:      (N,) sample times, seconds.
    names:  one name per plate ("1", "2", ...) or foot ("r", "l").
    force:  (N, P, 3) force of the ground on the body, newtons.
    cop:    (N, P, 3) centre of pressure, metres; NaN where the plate is unloaded.
    moment: (N, P, 3) free moment at the CoP (ground on body), N*m; NaN where unloaded.
    up:     the lab's vertical axis as "+X"/"-Y"/..., so ``vertical`` can be read.
    corners:(P, 4, 3) plate corners in metres, lab axes (C3D only), else None.
    loaded_threshold: vertical force (N) under which CoP/moment were masked.
    baseline: (P, 6) offsets subtracted from the analog channels (C3D) or None.
    """

    t: np.ndarray
    names: tuple[str, ...]
    force: np.ndarray
    cop: np.ndarray
    moment: np.ndarray
    up: str = "+Y"
    rate: float = float("nan")
    corners: np.ndarray | None = None
    loaded_threshold: float = 20.0
    baseline: np.ndarray | None = None
    source: str = "<memory>"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, float)
        self.names = tuple(self.names)
        n, p = self.t.shape[0], len(self.names)
        for key in ("force", "cop", "moment"):
            a = np.asarray(getattr(self, key), float)
            if a.shape != (n, p, 3):
                raise DataError(f"{self.source}: ForcePlateData.{key} shape {a.shape}, "
                                f"expected {(n, p, 3)}")
            setattr(self, key, a)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def _up(self) -> tuple[int, float]:
        ax = "XYZ".index(self.up[-1].upper())
        return ax, (-1.0 if self.up.startswith("-") else 1.0)

    @property
    def vertical(self) -> np.ndarray:
        """(N, P) vertical force component (positive = ground pushing the body up)."""
        ax, sg = self._up()
        return sg * self.force[:, :, ax]

    @property
    def free_moment(self) -> np.ndarray:
        """(N, P) free moment about the vertical axis, N*m."""
        ax, sg = self._up()
        return sg * self.moment[:, :, ax]

    def loaded(self, threshold: float | None = None) -> np.ndarray:
        """(N, P) bool: vertical force above ``threshold`` (default: ``loaded_threshold``)."""
        thr = self.loaded_threshold if threshold is None else threshold
        return self.vertical > thr

    def index(self, name: str) -> int:
        return self.names.index(name)

    def resample(self, t: np.ndarray) -> "ForcePlateData":
        """Values at times ``t`` by linear interpolation (NaN outside the record).

        Force and moment are interpolated as recorded; the CoP is interpolated and then
        masked again where the interpolated vertical force is below the threshold.  For a
        large rate reduction low-pass the plates first (no anti-alias filter is applied here).
        """
        t = np.asarray(t, float)
        def interp(a):
            out = np.empty((t.size,) + a.shape[1:])
            flat = a.reshape(a.shape[0], -1)
            o = out.reshape(t.size, -1)
            for k in range(flat.shape[1]):
                col = flat[:, k]
                ok = np.isfinite(col)
                if ok.sum() < 2:
                    o[:, k] = np.nan
                    continue
                o[:, k] = np.interp(t, self.t[ok], col[ok], left=np.nan, right=np.nan)
            return out
        force = interp(self.force)
        cop = interp(self.cop)
        mom = interp(self.moment)
        new = ForcePlateData(t=t, names=self.names, force=force, cop=cop, moment=mom,
                             up=self.up, rate=float("nan"), corners=self.corners,
                             loaded_threshold=self.loaded_threshold, baseline=self.baseline,
                             source=self.source)
        unl = ~(new.vertical > self.loaded_threshold)
        new.cop[unl] = np.nan
        new.moment[unl] = np.nan
        return new


def read_grf_mot(path, *, prefixes: dict[str, str] | None = None, up: str = "+Y",
                 loaded_threshold: float = 20.0) -> ForcePlateData:
    """Ground reaction forces from an OpenSim GRF .mot into :class:`ForcePlateData` per foot.

    prefixes: foot name -> column prefix; default ``{"r": "", "l": "1_"}`` (the gait2354
        convention: ``ground_force_v*``/``ground_force_p*``/``ground_torque_*`` and the same
        with ``1_``).  Forces in N, points in m, torques in N*m, axes as in the file.
    CoP and moment are set to NaN where the vertical force is <= ``loaded_threshold`` (the CoP
    written while a foot is unloaded is meaningless).
    """
    tab = read_mot(path, to_radians=False)
    prefixes = prefixes or {"r": "", "l": "1_"}
    names = tuple(prefixes)
    n = len(tab)
    force = np.empty((n, len(names), 3))
    cop = np.empty_like(force)
    mom = np.empty_like(force)
    for k, nm in enumerate(names):
        pre = prefixes[nm]
        for a, ax in enumerate("xyz"):
            force[:, k, a] = tab[f"{pre}ground_force_v{ax}"]
            cop[:, k, a] = tab[f"{pre}ground_force_p{ax}"]
            mom[:, k, a] = tab[f"{pre}ground_torque_{ax}"]
    # mean rate over the record: rounded time columns make single steps unreliable
    rate = float((n - 1) / (tab.time[-1] - tab.time[0])) if n > 1 else float("nan")
    fp = ForcePlateData(t=tab.time, names=names, force=force, cop=cop, moment=mom, up=up,
                        rate=rate, loaded_threshold=loaded_threshold, source=str(path))
    unl = ~fp.loaded()
    fp.cop[unl] = np.nan
    fp.moment[unl] = np.nan
    return fp
