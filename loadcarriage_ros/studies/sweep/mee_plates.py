"""MEE per joint, kinematics-only against plate-driven, on the same kinematics (no rclpy).

The paper's MEE (Aleshinsky, core/energetics.py) uses ground reactions predicted from the
kinematics (eqs 3a/3b and a double-support rule); :func:`mee_vs_plates` puts it beside the MEE
of the same recursion driven by measured plates (eqs 1a/1b, ``validation.measured_ground_id``),
so the report can say how far the sweep's kinematics-only MEE is from a plate-driven one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...core.pipeline import PipelineConfig
from ...core.types import SegmentFrames
@dataclass
class MeeComparison:
    """MEE per joint over the same gait cycles from two inverse dynamics on the same kinematics:
    ``kinematics`` (ground reactions predicted from the kinematics, the paper's method) and
    ``plates`` (driven by measured ground reactions). mee_* (C, J) J per cycle and joint, total
    (C,); joint_names; cycles [(start, end)]; label of the kinematics-only rule."""

    joint_names: tuple[str, ...]
    cycles: list[tuple[float, float]]
    mee_kinematics: np.ndarray
    mee_plates: np.ndarray
    label: str = ""

    @property
    def total_kinematics(self) -> np.ndarray:
        return self.mee_kinematics.sum(axis=1)

    @property
    def total_plates(self) -> np.ndarray:
        return self.mee_plates.sum(axis=1)

    @property
    def difference(self) -> np.ndarray:
        """Kinematics-only minus plate-driven, (C, J) J."""
        return self.mee_kinematics - self.mee_plates

    def per_joint(self, cycle: int = 0) -> list[dict[str, float]]:
        """Rows {joint, kinematics_J, plates_J, difference_J, difference_pct} of one cycle."""
        out = []
        for j, n in enumerate(self.joint_names):
            k, p = float(self.mee_kinematics[cycle, j]), float(self.mee_plates[cycle, j])
            out.append(dict(joint=n, kinematics_J=k, plates_J=p, difference_J=k - p,
                            difference_pct=100.0 * (k - p) / p if p > 0 else math.nan))
        return out


def compare_mee(t, strikes, kinematics_power, plate_power, joint_names, label="") -> MeeComparison:
    """:class:`MeeComparison` of two joint-power arrays (N, J) over the gait cycles between
    ``strikes`` (core.energetics.mee_per_cycle, Aleshinsky MEE = integral of |P_j|)."""
    from ...core.energetics import mee_per_cycle
    a = mee_per_cycle(t, kinematics_power, strikes, joint_names=joint_names)
    b = mee_per_cycle(t, plate_power, strikes, joint_names=joint_names)
    return MeeComparison(joint_names=tuple(joint_names),
                         cycles=[(float(x), float(y)) for x, y in zip(a.start, a.end)],
                         mee_kinematics=np.asarray(a.mee, float), mee_plates=np.asarray(b.mee, float),
                         label=label)


def mee_vs_plates(frames: SegmentFrames, cfg: PipelineConfig, plates, *,
                  transfer: str | None = None, cop_rule: str | None = None,
                  validation=None) -> MeeComparison:
    """MEE per joint, kinematics-only (the pipeline's predicted ground reactions with the given
    double-support rule) against plate-driven (``validation.measured_ground_id``: the same
    recursion, eqs 1a/1b, driven by the measured per-foot force and CoP), on the same zero-phase
    kinematics, pack off (the plates measured unloaded walking), over the kinematics' gait
    cycles (heel strike to heel strike of ``cfg.gait['cycle_foot']``). ``plates``: per-foot
    sagittal plates (names r, l) as ``validate`` reads them; ``validation``: a
    ``validation.Validation`` already computed for these frames (then ``plates`` may be None)."""
    from ...core.pipeline import heel_strikes
    from ..validation.analysis import measured_ground_id, validate_trial
    over = {k: v for k, v in (("transfer", transfer), ("cop_rule", cop_rule)) if v is not None}
    val = validation if validation is not None else validate_trial(frames, cfg, plates,
                                                                   id_params=over or None)
    res = val.result
    idr = val.idr
    if over and validation is not None:
        from ...core.inverse_dynamics import inverse_dynamics
        idr = inverse_dynamics(res.config.body, res.states, res.contact, None,
                               **dict(res.config.id_params, **over))
    meas = measured_ground_id(val)
    strikes = heel_strikes(res.events, res.config.gait["cycle_foot"])
    p = dict(res.config.id_params, **over)
    label = f"{p['transfer']}" + (f", cop rule {p['cop_rule']}" if p["transfer"] == "linear" else "")
    return compare_mee(res.t, strikes, idr.joint_power, meas.joint_power, idr.joint_names, label)





def plate_comparison(frames: SegmentFrames, cfg: PipelineConfig, plates,
                     rules: tuple[str, ...] = ("linear", "smooth")) -> dict:
    """Per double-support rule (``transfer``): the ground-reaction fit against the plates
    (``validation.validate_trial``) and the MEE kinematics-only against plate-driven
    (:func:`mee_vs_plates`) on the same kinematics: {"rules": {rule: {label, validation
    (summary), cycles, mee_kinematics_J, mee_plates_J (per cycle), per_joint (first cycle),
    comparison (the MeeComparison)}}}."""
    from ..validation.analysis import validate_trial
    out: dict = {"rules": {}}
    for transfer in rules:
        val = validate_trial(frames, cfg, plates, id_params={"transfer": transfer})
        cmp = mee_vs_plates(frames, cfg, None, validation=val, transfer=transfer)
        out["rules"][transfer] = {"label": cmp.label, "validation": val.summary,
                                  "cycles": cmp.cycles,
                                  "mee_kinematics_J": cmp.total_kinematics.tolist(),
                                  "mee_plates_J": cmp.total_plates.tolist(),
                                  "per_joint": cmp.per_joint(0), "comparison": cmp}
    return out


__all__ = ["MeeComparison", "compare_mee", "mee_vs_plates", "plate_comparison"]
