"""The whole model over a trial (batch) or frame by frame (streaming), from the same modules.

Stages (MODEL.md "Sequence per frame"):
  raw frames -> kinematics (gap fill, Butterworth, derivatives) -> gait events and contact
  -> pack dynamics (eqs 4-9, on the trunk motion) -> inverse dynamics (eqs 1, 3, transfer rules)
  -> joint power and MEE per gait cycle (Aleshinsky).

Two batch flavours:
  * ``lag=None`` (zero-phase, the paper's offline analysis): filtfilt kinematics, gait events
    with hindsight double-support durations, the pack repeated over one gait cycle to a steady
    state that initialises its integration through every frame (``pack_cycle=True``), or
    integrated through the trial from rest;
  * ``lag=L`` (what the streaming graph computes): fixed-lag kinematics, double-support duration
    predicted from earlier cycles, the pack integrated from rest through the frames. This equals
    :class:`StreamingPipeline` (and the ROS graph, which runs the same classes node by node)
    to rounding.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from .body import BodyModel
from .energetics import MeeAccumulator, MeeResult, MeeSample, mee_per_cycle
from .errors import ConfigError, DataError
from .gait import (ContactParams, ContactStep, ContactTracker, ContactTrackerState, GaitEvent,
                   GaitParams, contact_state, cycle_bounds, detect_events, heel_strikes,
                   track_contact)
from .inverse_dynamics import IDOptions, IDResult, InverseDynamicsStream, inverse_dynamics
from .estimators import ESTIMATOR_DEFAULTS, check_estimator
from .kinematics import (FixedLagKinematics, KinematicsParams, KinematicsStage, KinematicsState,
                         _rows, estimate_rate, segment_states)
from .screening import FrameScreen, RawFrame, ScreenParams, ScreenState, screen_frames
from .pack import PackIntegrator, PackModel, PackParams, PackResult, StrapForces, TrunkMotion, \
    pack_frame, simulate_pack, strap_forces
from .stages import field_defaults
from .types import BodyWrench, ContactState, SegmentFrames, SegmentStates

def _config_dir() -> Path:
    """The shipped config/ folder: next to the source tree (a checkout, an editable install), else
    <prefix>/share/loadcarriage_ros/config of the ament prefix that has the package (a colcon or
    system install: the ament resource index, share/ament_index/resource_index/packages)."""
    import os
    here = Path(__file__).resolve().parents[2] / "config"
    if (here / "pipeline.yaml").is_file():
        return here
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        marker = Path(prefix, "share", "ament_index", "resource_index", "packages",
                      "loadcarriage_ros")
        share = Path(prefix, "share", "loadcarriage_ros", "config")
        if marker.is_file() and (share / "pipeline.yaml").is_file():
            return share
    return here


CONFIG_DIR = _config_dir()
DEFAULT_PIPELINE_CONFIG = CONFIG_DIR / "pipeline.yaml"

@dataclass(frozen=True)
class CycleParams:
    """Parameters of the cycle-energetics stage (:class:`CycleEnergetics`), defaults held here:
    the foot whose heel strikes bound the gait cycles, and the MEE's NaN treatment and history
    (core/energetics.py ``MeeParams``)."""

    cycle_foot: str = "r"
    nan: str = "propagate"
    history: float = 10.0

    def __post_init__(self) -> None:
        if self.cycle_foot not in ("r", "l"):
            raise ConfigError(f"gait.cycle_foot = {self.cycle_foot!r}, expected r or l")


_KIN_KEYS = ("cutoff_hz", "order", "max_gap", "lag_frames", "estimator")
_GAIT_KEYS = ("confirm_frames", "window_s", "min_excursion", "hs_offset_s", "to_offset_s",
              "predict_frames")
_CONTACT_KEYS = ("ds_default_s", "ds_history")
_ID_KEYS = ("transfer", "r_to", "cop_rule")
_SCREEN_KEYS = ("length_tol_frac", "length_tol_m", "max_speed", "max_omega")
_KD = field_defaults(KinematicsParams, _KIN_KEYS)
_PD = field_defaults(PackParams, ("substeps", "start"))
_ID = field_defaults(IDOptions, _ID_KEYS)

#: Keys of the pipeline YAML and their defaults (config/pipeline.yaml documents each one). The
#: values are the stages' params defaults (KinematicsParams, GaitParams, ContactParams,
#: CycleParams, PackParams, IDOptions, ScreenParams): one place for each default.
_DEFAULTS: dict[str, dict[str, Any]] = {
    "body": {"model": "body_model.yaml", "mass": None},
    "kinematics": {**_KD, **{k: v for d in ESTIMATOR_DEFAULTS.values() for k, v in d.items()}},
    "gait": {**field_defaults(GaitParams, _GAIT_KEYS),
             **field_defaults(ContactParams, _CONTACT_KEYS),
             **field_defaults(CycleParams, ("cycle_foot",))},
    "pack": {"enabled": True, "model": "pack.yaml", **_PD},
    "inverse_dynamics": dict(_ID),
    "screening": {"enabled": True, **field_defaults(ScreenParams, _SCREEN_KEYS)},
}


@dataclass(frozen=True)
class PipelineConfig:
    """All parameters of one analysis (validated). ``lag_frames=None`` = zero-phase batch."""

    body: BodyModel
    pack: PackModel | None
    cutoff_hz: float = _KD["cutoff_hz"]
    order: int = _KD["order"]
    max_gap: int = _KD["max_gap"]
    lag_frames: int | None = _KD["lag_frames"]
    estimator: str = _KD["estimator"]
    estimator_params: Mapping[str, Any] = field(default_factory=dict)
    substeps: int = _PD["substeps"]
    pack_start: str = _PD["start"]
    transfer: str = _ID["transfer"]
    r_to: float = _ID["r_to"]
    cop_rule: str = _ID["cop_rule"]
    gait: Mapping[str, Any] = field(default_factory=lambda: dict(_DEFAULTS["gait"]))
    screening: Mapping[str, Any] | None = field(
        default_factory=lambda: {k: v for k, v in _DEFAULTS["screening"].items()
                                 if k != "enabled"})

    def kinematics_params(self, names, rate_hz: float, floor_y: float = 0.0) -> KinematicsParams:
        """The kinematics stage's params for a stream of segments ``names`` at ``rate_hz``."""
        names = tuple(names)
        return KinematicsParams(self.body.com_fractions(names), rate_hz, names, floor_y,
                                self.cutoff_hz, self.order, self.lag_frames, self.max_gap,
                                estimator=self.estimator,
                                estimator_params=self.estimator_params)

    def contact_stage_params(self, rate_hz: float) -> ContactParams:
        """The contact stage's params (gait events and contact state) at ``rate_hz``."""
        return ContactParams(GaitParams(rate_hz, **self.detector_params), **self.contact_params)

    @property
    def screen_params(self) -> ScreenParams | None:
        """The jump screen's params, or None when screening is disabled."""
        return None if self.screening is None else ScreenParams(**self.screening)

    @property
    def cycle_params(self) -> CycleParams:
        return CycleParams(self.gait["cycle_foot"])

    def make_kinematics(self, names, rate_hz: float, floor_y: float = 0.0) -> FixedLagKinematics:
        """The streaming kinematics of this config (estimator, lag; core/estimators.py)."""
        return KinematicsStage(self.kinematics_params(names, rate_hz, floor_y)).kin

    def make_screen(self, n_segments: int) -> FrameScreen | None:
        """The jump screen of raw frames (core/screening.py), or None when disabled."""
        p = self.screen_params
        return None if p is None else FrameScreen.from_params(n_segments, p)

    @property
    def id_params(self) -> dict[str, Any]:
        return {"transfer": self.transfer, "r_to": self.r_to, "cop_rule": self.cop_rule}

    @property
    def detector_params(self) -> dict[str, Any]:
        return {k: self.gait[k] for k in ("confirm_frames", "window_s", "min_excursion",
                                           "hs_offset_s", "to_offset_s", "predict_frames")
                if k in self.gait}

    @property
    def contact_params(self) -> dict[str, Any]:
        return {k: self.gait[k] for k in ("ds_default_s", "ds_history")}

    def with_lag(self, lag_frames: int | None) -> "PipelineConfig":
        return replace(self, lag_frames=lag_frames)

    def with_pack(self, pack: PackModel | None) -> "PipelineConfig":
        return replace(self, pack=pack)


def _merge(defaults: dict, given: Mapping | None, source: str) -> dict[str, dict[str, Any]]:
    out = {sec: dict(vals) for sec, vals in defaults.items()}
    if given is None:
        return out
    if not isinstance(given, Mapping):
        raise ConfigError(f"{source}: expected a mapping of sections {sorted(defaults)}")
    for sec, vals in given.items():
        if sec not in defaults:
            raise ConfigError(f"{source}: unknown section {sec!r}; known: {sorted(defaults)}")
        if vals is None:
            continue
        if not isinstance(vals, Mapping):
            raise ConfigError(f"{source}: section {sec!r} must be a mapping")
        for key, val in vals.items():
            if key not in defaults[sec]:
                raise ConfigError(f"{source}: unknown key {sec}.{key}; known: "
                                  f"{sorted(defaults[sec])}")
            out[sec][key] = val
    return out


def _number(d: dict, sec: str, key: str, source: str, *, integer: bool = False,
            positive: bool = False, allow_none: bool = False):
    val = d[sec][key]
    if val is None and allow_none:
        return None
    ok = isinstance(val, (int, float)) and not isinstance(val, bool) and math.isfinite(val)
    if ok and integer:
        ok = float(val).is_integer()
    if ok and positive:
        ok = val > 0
    if not ok:
        kind = "a positive " if positive else "a "
        raise ConfigError(f"{source}: {sec}.{key} = {val!r}, expected {kind}"
                          f"{'integer' if integer else 'number'}")
    return int(val) if integer else float(val)


def load_config(path: str | Path | None = None, *, overrides: Mapping | None = None,
                body_mass: float | None = None, pack: PackModel | None | str = "config",
                base_dir: str | Path | None = None) -> PipelineConfig:
    """Build a validated PipelineConfig from YAML (default ``config/pipeline.yaml``).

    ``overrides`` ({section: {key: value}}) win over the file; ``body_mass`` over body.mass;
    ``pack``: "config" = as the file says, None = no pack, or a PackModel.
    Paths inside the file are relative to the file's folder.
    """
    path = Path(path) if path is not None else DEFAULT_PIPELINE_CONFIG
    source = str(path)
    try:
        doc = yaml.safe_load(path.read_text()) if path.exists() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {exc}") from None
    if path.exists() and doc is not None and not isinstance(doc, Mapping):
        raise ConfigError(f"{source}: expected a mapping at the top level")
    d = _merge(_DEFAULTS, doc, source)
    d = _merge(d, overrides, "overrides")
    base = Path(base_dir) if base_dir is not None else path.parent
    mass = body_mass if body_mass is not None else d["body"]["mass"]
    if mass is None:
        raise ConfigError(f"{source}: body.mass is not set; give the subject's body mass (kg)")
    if not (isinstance(mass, (int, float)) and math.isfinite(mass) and 20 <= mass <= 300):
        raise ConfigError(f"{source}: body mass {mass!r} kg, expected a number in 20..300 kg")
    body_path = base / str(d["body"]["model"])
    body = BodyModel.from_yaml(body_path, float(mass))
    if isinstance(pack, PackModel) or pack is None:
        pack_model = pack
    elif pack == "config":
        pack_model = PackModel.from_yaml(base / str(d["pack"]["model"])) \
            if d["pack"]["enabled"] else None
    else:
        raise ConfigError(f"load_config: pack={pack!r}, expected 'config', None or a PackModel")
    lag = _number(d, "kinematics", "lag_frames", source, integer=True, allow_none=True)
    if lag is not None and lag < 0:
        raise ConfigError(f"{source}: kinematics.lag_frames = {lag}, expected >= 0 or null")
    # every estimator's keys are kept (a switch of estimator keeps its settings); the chosen
    # estimator's are validated here
    est_all = {k: d["kinematics"][k] for k in d["kinematics"]
               if any(k in v for v in ESTIMATOR_DEFAULTS.values())}
    est_name, est_checked = check_estimator(d["kinematics"]["estimator"], est_all,
                                            f"{source}: kinematics")
    est_params = {**est_all, **est_checked}
    gait = dict(d["gait"])
    scr = dict(d["screening"])
    enabled = scr.pop("enabled")
    if not isinstance(enabled, bool):
        raise ConfigError(f"{source}: screening.enabled = {enabled!r}, expected true or false")
    for key in scr:
        _number(d, "screening", key, source, positive=True)
    screening = {k: float(v) for k, v in scr.items()} if enabled else None
    if gait["cycle_foot"] not in ("r", "l"):
        raise ConfigError(f"{source}: gait.cycle_foot = {gait['cycle_foot']!r}, expected r or l")
    if d["pack"]["start"] not in ("rest", "static"):
        raise ConfigError(f"{source}: pack.start = {d['pack']['start']!r}, expected rest|static")
    return PipelineConfig(
        body=body, pack=pack_model,
        cutoff_hz=_number(d, "kinematics", "cutoff_hz", source, positive=True),
        order=_number(d, "kinematics", "order", source, integer=True, positive=True),
        max_gap=_number(d, "kinematics", "max_gap", source, integer=True),
        lag_frames=lag, estimator=est_name, estimator_params=est_params,
        substeps=_number(d, "pack", "substeps", source, integer=True, positive=True),
        pack_start=d["pack"]["start"],
        transfer=str(d["inverse_dynamics"]["transfer"]),
        r_to=_number(d, "inverse_dynamics", "r_to", source),
        cop_rule=str(d["inverse_dynamics"]["cop_rule"]),
        gait=gait, screening=screening,
    )


@dataclass
class TrialResult:
    """Everything the batch pipeline computed for one trial (rows = frames of ``states``)."""

    config: PipelineConfig
    states: SegmentStates
    events: list[GaitEvent]
    contact: ContactState
    pack: PackResult | None
    straps: StrapForces | None
    id: IDResult
    cycles: list[tuple[float, float]]
    mee: MeeResult
    pack_rows: np.ndarray | None = None   # rows of ``states`` the pack result covers
    report: Any = None
    screen: FrameScreen | None = None     # jump-screen counts (rejected segment-frames)

    @property
    def t(self) -> np.ndarray:
        return self.states.t


def first_cycle_rows(t: np.ndarray, bounds: list[tuple[float, float]]) -> tuple[int, int] | None:
    """Frame rows (i0, i1) nearest the first complete gait cycle's bounds, or None."""
    for a, b in bounds:
        i0 = int(np.argmin(np.abs(t - a)))
        i1 = int(np.argmin(np.abs(t - b)))
        if i1 - i0 >= 4:
            return i0, i1
    return None


@dataclass
class BatchInputs:
    """The front half of the batch pipeline (what every pack set of a sweep shares): screened
    frames' kinematics, gait events, contact, cycle bounds and heel strikes, and the trunk motion
    (None when some frame has no valid kinematics)."""

    states: SegmentStates
    events: list[GaitEvent]
    contact: ContactState
    bounds: list[tuple[float, float]]
    strikes: list[float]
    trunk: TrunkMotion | None
    predict: bool
    report: Any = None
    screen: FrameScreen | None = None


def prepare_batch(frames: SegmentFrames, cfg: PipelineConfig,
                  rate_hz: float | None = None) -> BatchInputs:
    """Screening, kinematics, gait events and contact of a trial (``run_batch``'s first half)."""
    rate = float(rate_hz) if rate_hz is not None else estimate_rate(frames.t)
    screen = None
    if cfg.screening is not None:
        frames, screen = screen_frames(frames, **cfg.screening)
    f = cfg.body.com_fractions(frames.names)
    states, report = segment_states(frames, f, cfg.cutoff_hz, cfg.order, cfg.max_gap,
                                    lag=cfg.lag_frames, rate_hz=rate, return_report=True,
                                    estimator=cfg.estimator,
                                    estimator_params=cfg.estimator_params)
    predict = cfg.lag_frames is not None
    if predict and cfg.gait.get("predict_frames"):
        # predicted gait events: the contact of each frame is what the tracker knew then
        events, contact, gstats = track_contact(states, rate, **cfg.detector_params,
                                                **cfg.contact_params)
        report.stats["gait"] = gstats
    else:
        events = detect_events(states, rate, **cfg.detector_params)
        contact = contact_state(events, states.t, predict=predict, **cfg.contact_params)
    trunk = TrunkMotion.from_states(states) if np.asarray(states.valid, bool).all() else None
    return BatchInputs(states=states, events=events, contact=contact,
                       bounds=cycle_bounds(events, cfg.gait["cycle_foot"]),
                       strikes=heel_strikes(events, cfg.gait["cycle_foot"]), trunk=trunk,
                       predict=predict, report=report, screen=screen)


def finish_batch(inp: BatchInputs, cfg: PipelineConfig, *, pack_cycle: bool = True,
                 cycle: tuple[int, int] | None = None) -> TrialResult:
    """Pack (eqs 4-9), strap forces, inverse dynamics (eqs 1, 3) and MEE on prepared inputs
    (``run_batch``'s second half). ``cycle`` overrides the steady cycle's rows."""
    states = inp.states
    pack = straps = None
    wrench = None
    pack_rows = None
    if cfg.pack is not None:
        if inp.trunk is None:
            bad = int((~np.asarray(states.valid, bool)).sum())
            raise DataError(f"run_batch: {bad} frame(s) without valid kinematics; the pack "
                            "integrator needs an unbroken trunk motion (fill or trim)")
        steady = pack_cycle and not inp.predict
        if steady and cycle is None:
            cycle = first_cycle_rows(states.t, inp.bounds)
            if cycle is None:
                raise DataError("run_batch: no complete gait cycle found for the steady-state "
                                "pack; use pack_cycle=False to integrate from rest")
        if not steady:
            cycle = None
        # with a steady cycle the pack is integrated through every frame (the steady cycle
        # only initialises it: simulate_pack(through=True)), so pack rows = trial rows
        pack = simulate_pack(inp.trunk, cfg.pack, substeps=cfg.substeps, cycle=cycle,
                             start=cfg.pack_start, through=cycle is not None)
        force, moment = pack.wrench.force, pack.wrench.moment
        pack_rows = np.arange(len(states))
        wrench = BodyWrench(segment="trunk", force=force, moment=moment)
        straps = strap_forces(wrench, inp.trunk.theta, cfg.pack)
    res = inverse_dynamics(cfg.body, states, inp.contact, wrench, **cfg.id_params)
    mee = mee_per_cycle(states.t, res.joint_power, inp.strikes, joint_names=res.joint_names)
    return TrialResult(config=cfg, states=states, events=inp.events, contact=inp.contact,
                       pack=pack, straps=straps, id=res, cycles=inp.bounds, mee=mee,
                       pack_rows=pack_rows, report=inp.report, screen=inp.screen)


def run_batch(frames: SegmentFrames, cfg: PipelineConfig, *, pack_cycle: bool = True,
              rate_hz: float | None = None) -> TrialResult:
    """The whole model over a trial (module docstring for the two flavours).

    With ``cfg.lag_frames=None`` and ``pack_cycle=True`` the pack is run to a steady state over
    the first complete gait cycle ("the gait cycle is repeated until the pack motion reaches a
    steady state"), and the inverse dynamics of that cycle's frames uses it; the steady cycle
    then initialises the pack, which is integrated through every other frame on the real trunk
    motion (forward after the cycle, backward before it; ``core.pack.simulate_pack(through=True)``),
    so later cycles of other lengths get their own pack motion, continuous across cycle bounds.
    """
    return finish_batch(prepare_batch(frames, cfg, rate_hz), cfg, pack_cycle=pack_cycle)


# ----------------------------------------------------------------------------- streaming
@dataclass
class FrameResult:
    """What the streaming pipeline produces for one frame (the graph publishes the same)."""

    t: float
    states: SegmentStates            # N = 1
    contact: ContactState            # N = 1
    pack: Any | None                 # PackSample
    straps: StrapForces | None
    id: IDResult                     # N = 1


@dataclass(frozen=True)
class MocapFrame:
    """One raw frame as it arrives: time, segment names, proximal and distal endpoints (S, 2)
    and the floor height (the input of :class:`KinematicsContact`)."""

    t: float
    proximal: Any
    distal: Any
    names: tuple
    floor_y: float = 0.0


@dataclass(frozen=True)
class KinematicsRow:
    """One output row of :class:`KinematicsContact`: the filtered states of the frame that fell
    due from the kinematics (N = 1; None for the contact-only rows of ``flush``) and what the
    contact stage answered to it (events confirmed, the contact of the frame that fell due)."""

    states: SegmentStates | None
    contact: ContactStep


@dataclass(frozen=True)
class KinematicsContactParams:
    """Parameters of :class:`KinematicsContact`: the analysis config (screening, kinematics,
    gait sections; the body's COM fractions) and the frame rate."""

    config: PipelineConfig
    rate_hz: float

    def __post_init__(self) -> None:
        if self.config.lag_frames is None:
            raise ConfigError("streaming kinematics need a fixed lag (kinematics.lag_frames), "
                              "not zero-phase")


@dataclass(frozen=True, eq=False)
class KinematicsContactState:
    """State of :class:`KinematicsContact`: the segment names and floor it was bound to (None
    before the first frame), and its three stages' states."""

    names: tuple | None
    floor_y: float
    screen: ScreenState | None
    kinematics: KinematicsState | None
    contact: ContactTrackerState


class KinematicsContact:
    """The front of the streaming chain, one composite stage (core/stages.py): jump screening
    (``FrameScreen``) -> fixed-lag kinematics (``KinematicsStage``) -> gait events and contact
    (``ContactTracker``). What the kinematics node runs, and the first link of
    :class:`StreamingPipeline`.

    ``step(MocapFrame)`` returns the :class:`KinematicsRow` of each frame the kinematics emitted
    (usually one); ``flush()`` the rows of the frames still held (kinematics, then contact).
    The stages are set up from the first frame (its names and floor; a later change of names
    is refused, DataError), or at once when ``names`` is given.
    """

    def __init__(self, params: KinematicsContactParams, names=None, floor_y: float = 0.0):
        self.params = params
        self.names: tuple | None = None
        self.floor_y = float(floor_y)
        self.screen: FrameScreen | None = None
        self.kinematics: KinematicsStage | None = None
        self.contact = ContactTracker.from_params(params.config.contact_stage_params(
            params.rate_hz))
        if names is not None:
            self._bind(tuple(names), float(floor_y))

    from_params = classmethod(lambda cls, params: cls(params))

    def _bind(self, names: tuple, floor_y: float) -> None:
        cfg = self.params.config
        kin = KinematicsStage(cfg.kinematics_params(names, self.params.rate_hz, floor_y))
        sp = cfg.screen_params            # (refused names leave the stage unbound: no change)
        self.screen = None if sp is None else FrameScreen.from_params(len(names), sp)
        self.kinematics, self.names, self.floor_y = kin, names, floor_y

    @property
    def state(self) -> KinematicsContactState:
        return KinematicsContactState(
            self.names, self.floor_y, None if self.screen is None else self.screen.state,
            None if self.kinematics is None else self.kinematics.state, self.contact.state)

    @classmethod
    def from_state(cls, params: KinematicsContactParams,
                   state: KinematicsContactState) -> "KinematicsContact":
        st = cls(params, state.names, state.floor_y)
        if state.screen is not None:
            st.screen = FrameScreen.from_state(st.screen.params, state.screen)
        if state.kinematics is not None:
            st.kinematics = KinematicsStage.from_state(st.kinematics.params, state.kinematics)
        st.contact = ContactTracker.from_state(st.contact.params, state.contact)
        return st

    def _rows(self, states: list[SegmentStates]) -> list[KinematicsRow]:
        return [KinematicsRow(st, self.contact.step(st)) for st in states]

    def step(self, x: MocapFrame) -> list[KinematicsRow]:
        return self.put(x.t, x.proximal, x.distal, x.names, x.floor_y)

    def put(self, t, proximal, distal, names, floor_y: float = 0.0) -> list[KinematicsRow]:
        """``step`` of the MocapFrame with these fields (without building one, nor the
        RawFrame between screening and kinematics)."""
        if names is not self.names:
            names = tuple(names)
            if self.names is None:
                self._bind(names, float(floor_y))
            elif names != self.names:
                raise DataError(f"segment names changed from {self.names} to {names}")
        if self.screen is not None:
            proximal, distal = self.screen.step(t, proximal, distal)
        return self._rows(_rows(self.kinematics.kin.step(t, proximal, distal)))

    def flush(self) -> list[KinematicsRow]:
        if self.kinematics is None:
            return []
        rows = self._rows(self.kinematics.flush())
        return rows + [KinematicsRow(None, c) for c in self.contact.flush()]


@dataclass(frozen=True)
class JoinParams:
    """Parameters of :class:`FrameJoin`: whether a pack wrench is part of a frame, and how many
    partial frames are held before the oldest is evicted (counted)."""

    with_pack: bool
    cache_frames: int = 240

    def __post_init__(self) -> None:
        if not (isinstance(self.cache_frames, int) and self.cache_frames >= 1):
            raise ConfigError(f"FrameJoin: cache_frames = {self.cache_frames!r}, expected an "
                              "integer >= 1")


@dataclass(frozen=True)
class FramePart:
    """One part of a frame for :class:`FrameJoin`: the frame's stamp ``key`` (its time, or the
    stamp in integer ns), ``kind`` "kin" (filtered states), "phase" (contact) or "pack" (pack
    output), the value, and for "kin" whether the kinematics are valid (invalid kinematics have
    no pack output: the frame completes without it)."""

    key: Any
    kind: str
    value: Any
    valid: bool = True
    frame: int | None = None          # the frame's number (kept with the "kin" part)


@dataclass(frozen=True)
class JoinState:
    """State of :class:`FrameJoin`: the partial frames held, oldest first, and the evictions."""

    held: tuple = ()
    evicted: int = 0


class FrameJoin:
    """The parts of each frame (states, contact, pack) joined by stamp, the stage before the
    inverse dynamics (core/stages.py). ``step(FramePart)`` returns the frames this part
    completed (a list of {kind: value}; a frame is complete with its states and its contact,
    plus its pack output when a pack is carried and the states are valid); the oldest partial
    frame beyond ``cache_frames`` is evicted and counted (``evicted``). ``flush()`` -> [] and
    counts the partial frames left as evicted."""

    def __init__(self, params: JoinParams):
        self.params = params
        self.held: OrderedDict = OrderedDict()     # key -> {kind: value}
        self._valid: dict = {}
        self.evicted = 0

    from_params = classmethod(lambda cls, params: cls(params))

    @property
    def state(self) -> JoinState:
        return JoinState(tuple((k, tuple(v.items()), self._valid.get(k, True))
                               for k, v in self.held.items()), self.evicted)

    @classmethod
    def from_state(cls, params: JoinParams, state: JoinState) -> "FrameJoin":
        j = cls(params)
        for k, parts, valid in state.held:
            j.held[k] = dict(parts)
            j._valid[k] = valid
        j.evicted = state.evicted
        return j

    def _complete(self, key, parts: dict) -> bool:
        if "kin" not in parts or "phase" not in parts:
            return False
        return not self.params.with_pack or "pack" in parts or not self._valid.get(key, True)

    def step(self, x: FramePart) -> list[dict]:
        return self.put(x.key, x.kind, x.value, x.valid, x.frame)

    def put(self, key, kind: str, value, valid: bool = True, frame: int | None = None
            ) -> list[dict]:
        """``step`` of the FramePart with these fields (without building one)."""
        parts = self.held.setdefault(key, {})
        parts[kind] = value
        if kind == "kin":
            self._valid[key] = bool(valid)
            if frame is not None:
                parts["frame"] = frame
        out = []
        if self._complete(key, parts):
            del self.held[key]
            self._valid.pop(key, None)
            out.append(parts)
        while len(self.held) > self.params.cache_frames:
            k, _ = self.held.popitem(last=False)
            self._valid.pop(k, None)
            self.evicted += 1
        return out

    def flush(self) -> list:
        self.evicted += len(self.held)
        self.held.clear()
        self._valid.clear()
        return []


@dataclass(frozen=True)
class DynamicsParams:
    """Parameters of :class:`FrameDynamics`: the body, the join's and the inverse dynamics'
    options (IDOptions), and the segment names when known in advance."""

    body: BodyModel
    join: JoinParams
    options: IDOptions = IDOptions()
    names: tuple | None = None


@dataclass(frozen=True)
class DynamicsState:
    """State of :class:`FrameDynamics`: the join's and the inverse dynamics' (DsMemory)."""

    join: JoinState
    id: Any


@dataclass(frozen=True)
class FrameLoads:
    """One output of :class:`FrameDynamics`: a completed frame's parts ({kind: value}: "kin"
    states, "phase" contact, "pack" wrench or absent, and whatever rode along) and its inverse
    dynamics (IDResult, N = 1)."""

    parts: dict
    id: IDResult


class FrameDynamics:
    """:class:`FrameJoin` -> ``InverseDynamicsStream`` (eqs 1, 3, transfer rules): the
    inverse-dynamics node's stage (core/stages.py). ``step(FramePart)`` (values: "kin"
    SegmentStates N = 1, "phase" ContactState N = 1, "pack" the pack's BodyWrench on the trunk)
    returns the :class:`FrameLoads` of the frame this part completed (none or one)."""

    def __init__(self, params: DynamicsParams):
        self.params = params
        self.join = FrameJoin(params.join)
        o = params.options
        self.id = InverseDynamicsStream(params.body, params.names,
                                        **{f.name: getattr(o, f.name) for f in fields(o)})

    from_params = classmethod(lambda cls, params: cls(params))

    @property
    def state(self) -> DynamicsState:
        return DynamicsState(self.join.state, self.id.state)

    @classmethod
    def from_state(cls, params: DynamicsParams, state: DynamicsState) -> "FrameDynamics":
        d = cls(params)
        d.join = FrameJoin.from_state(params.join, state.join)
        d.id.memory = state.id
        return d

    def step(self, x: FramePart) -> list[FrameLoads]:
        return self.put(x.key, x.kind, x.value, x.valid, x.frame)

    def put(self, key, kind: str, value, valid: bool = True, frame: int | None = None
            ) -> list[FrameLoads]:
        """``step`` of the FramePart with these fields (without building one)."""
        return [FrameLoads(parts, self.id.step(parts["kin"], parts["phase"], parts.get("pack")))
                for parts in self.join.put(key, kind, value, valid, frame)]

    def flush(self) -> list:
        return self.join.flush()


@dataclass(frozen=True)
class CycleInput:
    """Input of :class:`CycleEnergetics`: gait events that became known and/or one joint-power
    sample (t, (J,) W) with the joints' names (both None for events alone)."""

    t: float | None = None
    power: Any = None
    events: tuple = ()
    joint_names: tuple | None = None


@dataclass(frozen=True)
class CycleState:
    """State of :class:`CycleEnergetics`: the MEE accumulator's state and joints (None before
    the first power sample) and the cycle bounds received before it."""

    mee: Any = None
    joint_names: tuple | None = None
    n_joints: int | None = None
    pending: tuple = ()


class CycleEnergetics:
    """MEE per gait cycle from joint power and gait events, the last stage (core/stages.py):
    the heel strikes of ``cycle_foot`` bound the cycles (the batch's rule:
    ``gait.heel_strikes`` -> ``mee_per_cycle``), fed to a :class:`MeeAccumulator` with the
    power samples. ``step(CycleInput)`` returns the cycles completed. The accumulator is set up
    from the first power sample (its joints) unless ``joint_names`` is given; bounds that come
    before are held and applied first. ``flush()`` -> [] (a cycle without its closing heel
    strike is not complete; the accumulator counts it)."""

    def __init__(self, params: CycleParams, joint_names=None, n_joints: int | None = None):
        self.params = params
        self.acc: MeeAccumulator | None = None
        self._pending: list[float] = []
        if joint_names is not None or n_joints is not None:
            self._bind(joint_names, n_joints)

    from_params = classmethod(lambda cls, params: cls(params))

    def _bind(self, joint_names, n_joints) -> None:
        names = None if joint_names is None else tuple(joint_names)
        J = len(names) if names is not None else int(n_joints)
        self.acc = MeeAccumulator(J, names, self.params.nan, self.params.history)

    @property
    def state(self) -> CycleState:
        if self.acc is None:
            return CycleState(pending=tuple(self._pending))
        return CycleState(self.acc.state, self.acc.joint_names, self.acc.J)

    @classmethod
    def from_state(cls, params: CycleParams, state: CycleState) -> "CycleEnergetics":
        c = cls(params)
        c._pending = list(state.pending)
        if state.mee is not None:
            c.acc = MeeAccumulator.from_state(
                MeeAccumulator(state.n_joints, state.joint_names, params.nan,
                               params.history).params, state.mee)
        return c

    def step(self, x: CycleInput) -> list:
        return self.put(x.t, x.power, x.events, x.joint_names)

    def put(self, t, power, events=(), joint_names=None) -> list:
        """``step`` of the CycleInput with these fields (without building one)."""
        bounds = heel_strikes(events, self.params.cycle_foot) if events else []
        if self.acc is None:
            if power is None:
                self._pending.extend(bounds)
                return []
            self._bind(joint_names, len(power))
            held, self._pending = tuple(self._pending), []
            out = self.acc.put(None, None, held) if held else []
            return out + self.acc.put(t, power, bounds)
        if power is None and not bounds:
            return []
        return self.acc.put(t, power, bounds)

    def flush(self) -> list:
        return []


class StreamingPipeline:
    """Frame-by-frame form of :func:`run_batch` with ``lag_frames = L``: the chain of stages the
    graph's nodes run, one per node.

    :class:`KinematicsContact` (screening, kinematics, contact) -> ``pack_frame`` (pack, eqs
    4-9, and straps) -> :class:`FrameDynamics` (``FrameJoin``: states + contact + pack wrench
    of a frame, then ``InverseDynamicsStream``, eqs 1, 3) -> :class:`CycleEnergetics` (MEE
    per cycle).
    ``step(t, proximal, distal)`` returns the FrameResults that fell due (usually one, for the
    frame ``L + confirm_frames`` frames back) and the cycles completed (``completed``: the last
    ``keep_cycles`` of them, so a long stream keeps bounded memory).
    ``flush()`` drains the frames held at the end of the data.
    """

    def __init__(self, cfg: PipelineConfig, names, rate_hz: float, floor_y: float = 0.0,
                 keep_cycles: int = 1000):
        if cfg.lag_frames is None:
            raise ConfigError("StreamingPipeline needs a fixed lag (lag_frames), not zero-phase")
        self.cfg = cfg
        self.names = tuple(names)
        self.floor_y = float(floor_y)
        self.front = KinematicsContact(KinematicsContactParams(cfg, rate_hz), self.names,
                                       self.floor_y)
        self.pack = None if cfg.pack is None else PackIntegrator.from_params(
            PackParams(cfg.pack, cfg.substeps, cfg.pack_start))
        self.dynamics = FrameDynamics(DynamicsParams(
            cfg.body, JoinParams(with_pack=self.pack is not None), IDOptions(**cfg.id_params),
            self.names))
        self.cycles = CycleEnergetics(cfg.cycle_params, cfg.body.resolve(self.names).joint_names)
        self.completed: deque = deque(maxlen=int(keep_cycles))

    # the stages inside, by their older names
    kin = property(lambda self: self.front.kinematics.kin)
    screen = property(lambda self: self.front.screen)
    contact = property(lambda self: self.front.contact)
    mee = property(lambda self: self.cycles.acc)
    id = property(lambda self: self.dynamics.id)
    _held = property(lambda self: self.dynamics.join.held)

    def _chain(self, rows: list[KinematicsRow]) -> list[FrameResult]:
        out: list[FrameResult] = []
        for row in rows:
            st = row.states
            if st is not None:
                t = float(st.t[0])
                valid = bool(st.valid[0])
                dyn = self.dynamics
                if self.pack is not None and valid:
                    sample, straps = pack_frame(self.pack, st)
                    dyn.put(t, "pack_out", (sample, straps))
                    dyn.put(t, "pack", sample.wrench)
                dyn.put(t, "kin", st, valid)
            c = row.contact
            if c.events:
                self.completed.extend(self.cycles.put(None, None, c.events))
            if c.contact is not None:
                for done in self.dynamics.put(c.t, "phase", c.contact):
                    out.append(self._finish(c.t, done))
        return out

    def _finish(self, t: float, done: FrameLoads) -> FrameResult:
        parts, res = done.parts, done.id
        sample, straps = parts.get("pack_out", (None, None))
        done_cycles = self.cycles.put(t, res.joint_power[0])
        if done_cycles:
            self.completed.extend(done_cycles)
        return FrameResult(t=t, states=parts["kin"], contact=parts["phase"], pack=sample,
                           straps=straps, id=res)

    def step(self, t: float, proximal, distal) -> list[FrameResult]:
        return self._chain(self.front.put(t, proximal, distal, self.names, self.floor_y))

    def flush(self) -> list[FrameResult]:
        return self._chain(self.front.flush())


# ----------------------------------------------------------------------------- looping
def loop_cycle_rows(frames: SegmentFrames, cfg: PipelineConfig) -> tuple[int, int] | None:
    """Rows (i0, i1) of the first complete gait cycle of a trial, the cycle a looped replay
    repeats: zero-phase kinematics (``segment_states``), gait events (``detect_events``), the
    heel strikes of ``gait.cycle_foot`` and :func:`first_cycle_rows`; None when there is none."""
    st = segment_states(frames, cfg.body.com_fractions(frames.names), cfg.cutoff_hz, cfg.order,
                        cfg.max_gap)
    hs = heel_strikes(detect_events(st, **cfg.detector_params), cfg.gait["cycle_foot"])
    return first_cycle_rows(st.t, list(zip(hs[:-1], hs[1:])))


def loop_frames(frames: SegmentFrames, i0: int, i1: int, repeats: int) -> SegmentFrames:
    """Frames i0..i1-1 (one gait cycle) repeated ``repeats`` times, seamlessly stitched.

    Repeat r is shifted by r times the cycle period in time and by r times the cycle's forward
    progression (mean displacement of all endpoints from frame i0 to frame i1) in X, so an
    overground trial keeps walking forward and a treadmill trial stays in place.
    """
    if not (0 <= i0 < i1 < len(frames)) or i1 - i0 < 4:
        raise DataError(f"loop_frames: cycle rows ({i0}, {i1}) outside the {len(frames)} frames "
                        "or shorter than 4 frames")
    if not (isinstance(repeats, (int, np.integer)) and repeats >= 1):
        raise ConfigError(f"loop_frames: repeats = {repeats!r}, expected an integer >= 1")
    period = float(frames.t[i1] - frames.t[i0])
    both = np.concatenate([frames.proximal, frames.distal], axis=1)
    dx = float(np.nanmean(both[i1, :, 0] - both[i0, :, 0]))
    if not math.isfinite(dx):
        raise DataError(f"loop_frames: no endpoint seen at both frame {i0} and frame {i1}")
    L = i1 - i0
    r = np.repeat(np.arange(repeats), L)
    rows = np.tile(np.arange(i0, i1), repeats)
    t = frames.t[rows] - frames.t[i0] + r * period
    shift = np.zeros((rows.size, 1, 2))
    shift[:, 0, 0] = r * dx
    return SegmentFrames(t=t, names=frames.names, proximal=frames.proximal[rows] + shift,
                         distal=frames.distal[rows] + shift, floor_y=frames.floor_y)
