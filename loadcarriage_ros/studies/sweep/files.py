"""The files of a sweep: ``sweep.csv``, ``history_<label>.csv`` and ``sweep.json``."""

from __future__ import annotations

from typing import Any, Mapping

from ...io.tables import write_history_csv, write_rows_csv
from .engine import SweepResult


def history_filename(label: str) -> str:
    return f"history_{label}.csv"


def write_sweep(result: SweepResult, out_dir, meta: Mapping[str, Any] | None = None) -> list:
    """``sweep.csv`` (one row per set), ``history_<label>.csv`` per chosen set and
    ``sweep.json`` (inputs, cycle, timing). Returns the paths written."""
    import json
    from pathlib import Path
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "sweep.csv"]
    write_rows_csv(paths[0], result.columns, result.rows)
    for label, table in result.histories.items():
        p = out / history_filename(label)
        write_history_csv(p, table)
        paths.append(p)
    doc = dict(meta or {})
    doc.update(result.info)
    doc.update(sets=len(result.sets), frames=result.frames, workers=result.workers,
               prepare_s=result.prepare_s, sweep_wall_s=result.wall_s,
               histories=sorted(result.histories),
               column_notes=("peak = max |x| and range = max - min over frames i0..i1 of the "
                             "steady pack cycle; pack force/moment = eq. 9 wrench on the trunk; "
                             "joint forces parent on child, vertical = global Y, shear = global X; "
                             "see loadcarriage_ros/studies/sweep/engine.py"))
    (out / "sweep.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    paths.append(out / "sweep.json")
    return paths



#: Columns of ``mee.csv`` (one row per rule and joint, first gait cycle).
PLATE_MEE_COLUMNS = ("rule", "joint", "kinematics_J", "plates_J", "difference_J", "difference_pct")


def write_plate_comparison(comparison: Mapping[str, Any], out_dir) -> list:
    """``mee.csv`` (:data:`PLATE_MEE_COLUMNS`) and ``validation.json`` (everything but the
    MeeComparison objects) of a ``mee_plates.plate_comparison`` result (with the trial's
    ``trial``, ``grf``, ``body_mass_kg``). Returns the paths written."""
    import json
    from pathlib import Path
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = [dict(rule=d["comparison"].label, **r)
            for d in comparison["rules"].values() for r in d["comparison"].per_joint(0)]
    write_rows_csv(out / "mee.csv", list(PLATE_MEE_COLUMNS), rows)
    js = {k: v for k, v in comparison.items() if k != "rules"}
    js["rules"] = {t: {k: v for k, v in d.items() if k != "comparison"}
                   for t, d in comparison["rules"].items()}
    (out / "validation.json").write_text(json.dumps(js, indent=2, default=float) + "\n")
    return [out / "mee.csv", out / "validation.json"]


__all__ = ["history_filename", "write_sweep", "PLATE_MEE_COLUMNS", "write_plate_comparison"]
