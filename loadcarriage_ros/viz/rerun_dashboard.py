"""The Rerun dashboard of the graph's outputs: entity layout, colours, logging and blueprint.

Pure (no rclpy): it takes message-like objects (rclpy messages in the node, rosbags-decoded
messages in ``loadcarriage rerun``) with the fields of ``msg/*.msg`` and logs them, in batches, to
a ``rerun.RecordingStream``. The live node (``ros/rerun_node.py``) and the exporter
(``commands/rerun.py``) share :class:`DashboardLogger` and :func:`blueprint`, so a live run and a
replay of its recording give the same picture.

What is logged (values are the published ones, unchanged, except the stated unit changes):

* time lines ``frame`` (the mocap frame number, sequence) and ``mocap_time`` (the frame's
  header stamp, duration in s); a cycle's MEE is logged at its closing stamp.
* ``sagittal/body/...``: the 13 segments (``SegmentKinematics`` endpoints, m, sagittal X forward
  / Y up; MODEL.md "Frames and segments"), the pack as a 0.35 m x 0.20 m block along the trunk
  axis centred on the pack COM (``PackState.pack_com_*``), the ground reaction of each foot as
  an arrow at its centre of pressure (1 m per ``GRF_N_PER_M`` N) and the pack's resultant force on
  the trunk (``StrapForces.resultant_*``, eq 9) at the trunk COM (1 m per ``PACK_N_PER_M`` N).
  ``sagittal`` flips Y for the 2-D view (whose y points down) and ``sagittal/body`` follows the
  pelvis COM in X, so the child entities hold the published coordinates.
* ``plots/...``: a few scalar series per entity (``Plot``: names and colours in a static
  ``SeriesLines``, one ``Scalars`` row per message):
  strap forces ON THE TRUNK in the pack frame (eq 6-8), the resultant pack wrench (eq 9), the
  pack slide u and u_rel (eqs 4-5, in mm), ground reactions per foot, hip/knee/ankle joint forces
  and moments (parent on child), and MEE per gait cycle (Aleshinsky; MODEL.md "Energetics").
* ``energetics/mee_per_cycle``: a bar chart of MEE [J] over the completed cycles so far.

Right side = warm (red), left side = cool (blue) in every panel and in the stick figure.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from ..io import topics as _topics

APP_ID = "loadcarriage_ros"

# topics, by their names in the default namespace (io/topics.py: the graph's names, no rclpy)
NS = _topics.NS
T_KINEMATICS = _topics.absolute(_topics.T_KINEMATICS)
T_PACK_STATE = _topics.absolute(_topics.T_PACK_STATE)
T_PACK_STRAPS = _topics.absolute(_topics.T_PACK_STRAPS)
T_GROUND_RIGHT = _topics.absolute(_topics.T_GROUND_RIGHT)
T_GROUND_LEFT = _topics.absolute(_topics.T_GROUND_LEFT)
T_JOINT_LOADS = _topics.absolute(_topics.T_JOINT_LOADS)
T_ENERGETICS = _topics.absolute(_topics.T_ENERGETICS)
TOPICS = (T_KINEMATICS, T_PACK_STATE, T_PACK_STRAPS, T_GROUND_RIGHT, T_GROUND_LEFT,
          T_JOINT_LOADS, T_ENERGETICS)
PACK_TOPICS = (T_PACK_STATE, T_PACK_STRAPS)

TL_FRAME = "frame"
TL_TIME = "mocap_time"
WINDOW_S = 4.0                 #: visible range of the time-series panels, s before the cursor

GRF_N_PER_M = 1000.0           #: ground-reaction arrows: 1 m per 1000 N
PACK_N_PER_M = 250.0           #: pack-force arrow: 1 m per 250 N (the pack force is ~10x smaller)
PACK_HEIGHT = 0.35             #: drawn pack block along the trunk axis, m (config/pack.yaml box)
PACK_DEPTH = 0.20              #: drawn pack block normal to the trunk, m

# colours (RGB): right warm, left cool, everywhere
RIGHT = (228, 26, 28)
RIGHT_LIGHT = (253, 141, 60)
LEFT = (31, 120, 220)
LEFT_LIGHT = (107, 200, 230)
MIDLINE = (210, 210, 210)
PACK_COLOUR = (166, 118, 29)
PACK_FORCE_COLOUR = (255, 215, 0)
FLOOR_COLOUR = (120, 120, 120)
SHOULDER_N, SHOULDER_T = (27, 158, 119), (141, 211, 120)
HIP_N, HIP_T = (117, 112, 179), (190, 174, 212)
RES_X, RES_Y, RES_M = (23, 190, 207), (188, 189, 34), (255, 215, 0)
U_COLOUR, U_REL_COLOUR = (231, 41, 138), (247, 182, 210)
SAG_COLOUR = (120, 120, 120)
MEE_COLOUR = (255, 215, 0)


def side_colour(name: str, light: bool = False) -> tuple[int, int, int]:
    """Colour of a segment/joint/foot name: ..._r / right -> red, ..._l / left -> blue."""
    if name.endswith("_r") or name == "right":
        return RIGHT_LIGHT if light else RIGHT
    if name.endswith("_l") or name == "left":
        return LEFT_LIGHT if light else LEFT
    return MIDLINE


@dataclass(frozen=True)
class Plot:
    """One plotted entity: several scalar series of one topic (one ``Scalars`` row per message,
    one entry per series), their legend names (with units) and colours. ``fields`` are message
    fields, or ``"field@joint"`` for an entry of a JointLoads array; values are multiplied by
    ``scale`` (1000 for m -> mm)."""

    path: str
    topic: str
    names: tuple[str, ...]
    colours: tuple[tuple[int, int, int], ...]
    fields: tuple[str, ...]
    scale: float = 1.0

    def values(self, msgs: Sequence, joint_index: dict[str, int] | None = None) -> np.ndarray:
        """(N, len(fields)) array of the plotted values of ``msgs``."""
        cols = []
        for f in self.fields:
            if "@" in f:
                field, joint = f.split("@")
                j = (joint_index or {}).get(joint)
                cols.append(np.array([getattr(m, field)[j] if j is not None else np.nan
                                      for m in msgs], dtype=float))
            else:
                cols.append(np.array([getattr(m, f) for m in msgs], dtype=float))
        out = np.stack(cols, axis=-1)
        return out * self.scale if self.scale != 1.0 else out


STRAPS_PLOT = Plot("plots/straps", T_PACK_STRAPS,
                   ("shoulder normal [N]", "shoulder tangential [N]", "hip belt normal [N]",
                    "hip belt tangential [N]"), (SHOULDER_N, SHOULDER_T, HIP_N, HIP_T),
                   ("shoulder_normal", "shoulder_tangential", "hip_normal", "hip_tangential"))
PACK_FORCE_PLOT = Plot("plots/pack_force", T_PACK_STRAPS,
                       ("pack force x (fwd) [N]", "pack force y (up) [N]"), (RES_X, RES_Y),
                       ("resultant_x", "resultant_y"))
PACK_MOMENT_PLOT = Plot("plots/pack_moment", T_PACK_STRAPS, ("pack moment on trunk [N·m]",),
                        (RES_M,), ("resultant_moment",))
PACK_SLIDE_PLOT = Plot("plots/pack_slide", T_PACK_STATE, ("u [mm]", "u_rel [mm]",
                                                            "static sag m_p g / K [mm]"),
                       (U_COLOUR, U_REL_COLOUR, SAG_COLOUR), ("u", "u_rel", "sag"), scale=1000.0)
PACK_PLOTS = (STRAPS_PLOT, PACK_FORCE_PLOT, PACK_MOMENT_PLOT, PACK_SLIDE_PLOT)


def ground_plot(foot: str) -> Plot:
    return Plot(f"plots/ground/{foot}", T_GROUND_RIGHT if foot == "right" else T_GROUND_LEFT,
                (f"{foot} vertical [N]", f"{foot} fore-aft [N]"),
                (side_colour(foot), side_colour(foot, light=True)), ("force_y", "force_x"))


GROUND_PLOTS = (ground_plot("right"), ground_plot("left"))
LEG_JOINTS = ("hip", "knee", "ankle")
SIDES = (("r", "right"), ("l", "left"))


def joint_plots(joint: str) -> tuple[Plot, Plot]:
    """(force, moment) plots of a leg joint (hip, knee, ankle), right and left."""
    force = Plot(f"plots/joints/{joint}/force", T_JOINT_LOADS,
                 tuple(f"{side} {c} [N]" for _s, side in SIDES for c in ("vertical", "fore-aft")),
                 tuple(side_colour(side, light) for _s, side in SIDES for light in (False, True)),
                 tuple(f"{f}@{joint}_{s}" for s, _side in SIDES for f in ("force_y", "force_x")))
    moment = Plot(f"plots/joints/{joint}/moment", T_JOINT_LOADS,
                  tuple(f"{side} moment [N·m]" for _s, side in SIDES),
                  tuple(side_colour(side) for _s, side in SIDES),
                  tuple(f"moment@{joint}_{s}" for s, _side in SIDES))
    return force, moment


JOINT_PLOTS = tuple(p for j in LEG_JOINTS for p in joint_plots(j))


MEE_SERIES_PATH = "plots/mee/total"
MEE_BAR_PATH = "energetics/mee_per_cycle"
BODY = "sagittal/body"
SEGMENTS_PATH = f"{BODY}/segments"
PACK_PATH = f"{BODY}/pack"
PACK_ARROW_PATH = f"{BODY}/pack_force"
FLOOR_PATH = f"{BODY}/floor"


def grf_arrow_path(foot: str) -> str:
    return f"{BODY}/ground/{foot}"


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class DashboardLogger:
    """Logs batches of graph messages to a Rerun recording (see the module docstring).

    ``log(topic, msgs)`` takes the messages of one topic in arrival order and sends them as
    columns (one ``send_columns`` per entity and batch, so the cost per frame stays small).
    Kinematics must be logged before the pack/ground messages of the same frames for the pack
    block and the pack arrow to sit on the trunk (the graph delivers them in that order; the
    exporter logs topic by topic in that order); otherwise the latest trunk known is used.
    """

    def __init__(self, rec, *, with_pack: bool = True, cache_frames: int = 4096):
        import rerun as rr
        self.rr = rr
        self.rec = rec
        self.with_pack = bool(with_pack)
        self.cache_frames = int(cache_frames)
        self._trunk: "OrderedDict[int, tuple]" = OrderedDict()   # frame -> (bottom, top, com)
        self._frame_of_stamp: "OrderedDict[int, int]" = OrderedDict()
        self._last_trunk = None
        self._last_pelvis_x = 0.0
        self._seg_index: dict[str, int] | None = None
        self._joint_index: dict[str, int] | None = None
        self.mee: list[tuple[int, float]] = []      # (cycle, mee_total J)
        self.not_drawn = 0      #: kinematics frames whose arrays do not match the names (counted)
        self.logged: dict[str, int] = {}
        self._log_static()

    # -- static set-up ----------------------------------------------------------------------------
    def _log_static(self) -> None:
        rr, rec = self.rr, self.rec
        # sagittal Y up -> the 2-D view's y down
        rec.log("sagittal", rr.Transform3D(mat3x3=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), static=True)
        plots = (PACK_PLOTS if self.with_pack else ()) + GROUND_PLOTS + JOINT_PLOTS
        for pl in plots:
            rec.log(pl.path, rr.SeriesLines(names=list(pl.names), colors=list(pl.colours),
                                            widths=[2.0] * len(pl.names)), static=True)
        rec.log(MEE_SERIES_PATH, rr.SeriesPoints(names="MEE per cycle [J]", colors=MEE_COLOUR,
                                                 marker_sizes=6.0), static=True)
        for foot in ("right", "left"):
            rec.log(grf_arrow_path(foot),
                    rr.Arrows2D.from_fields(colors=[side_colour(foot, light=True)],
                                            radii=[0.016], draw_order=[40.0]),
                    static=True)
        if self.with_pack:
            rec.log(PACK_PATH, rr.LineStrips2D.from_fields(colors=[PACK_COLOUR],
                                                           radii=[PACK_DEPTH / 2],
                                                           draw_order=[5.0]), static=True)
            rec.log(PACK_ARROW_PATH,
                    rr.Arrows2D.from_fields(colors=[PACK_FORCE_COLOUR], radii=[0.01],
                                            draw_order=[40.0]), static=True)

    def _first_kinematics(self, msg) -> None:
        rr = self.rr
        names = list(msg.names)
        self._seg_index = {n: i for i, n in enumerate(names)}
        colours = [side_colour(n) for n in names]
        radii = [0.045 if n in ("trunk", "pelvis") else 0.02 for n in names]
        self.rec.log(SEGMENTS_PATH, rr.LineStrips2D.from_fields(colors=colours, radii=radii,
                                                                labels=names, show_labels=[False],
                                                                draw_order=[20.0]), static=True)
        fy = float(msg.floor_y)
        self.rec.log(FLOOR_PATH, rr.LineStrips2D([[[-1000.0, fy], [1000.0, fy]]],
                                                 colors=[FLOOR_COLOUR], radii=[0.005]),
                     static=True)

    # -- helpers ----------------------------------------------------------------------------------
    def _index(self, msgs) -> list:
        rr = self.rr
        frames = [int(m.frame) for m in msgs]
        t = [_stamp_ns(m.header.stamp) for m in msgs]
        return [rr.TimeColumn(TL_FRAME, sequence=frames),
                rr.TimeColumn(TL_TIME, duration=np.asarray(t, dtype=np.int64).astype(
                    "timedelta64[ns]"))]

    def _plot(self, plot: Plot, index, msgs) -> None:
        v = plot.values(msgs, self._joint_index)
        self.rr.send_columns(plot.path, indexes=index,
                             columns=self.rr.Scalars.columns(scalars=v.reshape(-1)).partition(
                                 np.full(len(msgs), v.shape[1])), recording=self.rec)

    def _count(self, topic: str, n: int) -> None:
        self.logged[topic] = self.logged.get(topic, 0) + n

    def _remember(self, cache: OrderedDict, key, value) -> None:
        cache[key] = value
        while len(cache) > self.cache_frames:
            cache.popitem(last=False)

    def trunk_of(self, frame: int):
        """(bottom, top, com) of the trunk at ``frame`` (or the latest known), or None."""
        return self._trunk.get(int(frame), self._last_trunk)

    # -- per topic --------------------------------------------------------------------------------
    def log(self, topic: str, msgs: Sequence) -> None:
        """Log the messages of one topic (in arrival order)."""
        if not msgs:
            return
        fn = {T_KINEMATICS: self.log_kinematics, T_PACK_STATE: self.log_pack_state,
              T_PACK_STRAPS: self.log_straps, T_GROUND_RIGHT: self.log_ground,
              T_GROUND_LEFT: self.log_ground, T_JOINT_LOADS: self.log_joint_loads,
              T_ENERGETICS: self.log_energetics}.get(topic)
        if fn is None:
            return
        fn(list(msgs))
        self._count(topic, len(msgs))

    def log_kinematics(self, msgs: list) -> None:
        """Stick figure: the 13 segments' endpoints (SegmentKinematics; MODEL.md frames)."""
        rr = self.rr
        if self._seg_index is None:
            self._first_kinematics(msgs[0])
        idx = self._seg_index
        n_seg = len(idx)
        keep = [m for m in msgs if all(len(getattr(m, f)) == n_seg for f in
                                       ("proximal_x", "proximal_y", "distal_x", "distal_y"))]
        self.not_drawn += len(msgs) - len(keep)
        if not keep:
            return          # malformed frames are not drawn (the graph validates upstream)
        px = np.array([m.proximal_x for m in keep], dtype=float)
        py = np.array([m.proximal_y for m in keep], dtype=float)
        dx = np.array([m.distal_x for m in keep], dtype=float)
        dy = np.array([m.distal_y for m in keep], dtype=float)
        n = len(keep)
        seg = np.empty((n, n_seg, 2, 2))
        seg[:, :, 0, 0], seg[:, :, 0, 1], seg[:, :, 1, 0], seg[:, :, 1, 1] = px, py, dx, dy
        has_com = all(len(m.com_x) == n_seg for m in keep)
        if has_com:
            com = np.stack([np.array([m.com_x for m in keep], dtype=float),
                            np.array([m.com_y for m in keep], dtype=float)], axis=-1)
        else:
            com = 0.5 * (seg[:, :, 0] + seg[:, :, 1])
        ip, it = idx.get("pelvis"), idx.get("trunk")
        pelvis_x = np.empty(n)
        for k, m in enumerate(keep):
            if ip is not None and math.isfinite(com[k, ip, 0]):
                self._last_pelvis_x = float(com[k, ip, 0])
            pelvis_x[k] = self._last_pelvis_x
            self._remember(self._frame_of_stamp, _stamp_ns(m.header.stamp), int(m.frame))
            if it is not None:
                a, b = seg[k, it, 0], seg[k, it, 1]
                bottom, top = (a, b) if a[1] <= b[1] else (b, a)
                c = com[k, it]
                if math.isfinite(a[0] + a[1] + b[0] + b[1] + c[0] + c[1]):
                    self._last_trunk = (bottom, top, c)
                    self._remember(self._trunk, int(m.frame), self._last_trunk)
        index = self._index(keep)
        rr.send_columns(SEGMENTS_PATH, indexes=index,
                        columns=rr.LineStrips2D.columns(strips=seg.reshape(n * n_seg, 2, 2))
                        .partition(np.full(n, n_seg)), recording=self.rec)
        tr = np.zeros((n, 3))
        tr[:, 0] = -pelvis_x
        rr.send_columns(BODY, indexes=index, columns=rr.Transform3D.columns(translation=tr),
                        recording=self.rec)

    def log_pack_state(self, msgs: list) -> None:
        """Pack slide u, u_rel (eqs 4-5, mm) and the pack block at its COM along the trunk axis."""
        index = self._index(msgs)
        self._plot(PACK_SLIDE_PLOT, index, msgs)
        n = len(msgs)
        c = np.array([[m.pack_com_x, m.pack_com_y] for m in msgs], dtype=float)
        e = np.tile([0.0, 1.0], (n, 1))
        for k, m in enumerate(msgs):
            tr = self.trunk_of(m.frame)
            if tr is not None:
                d = tr[1] - tr[0]
                e[k] = d / (np.hypot(d[0], d[1]) or 1.0)
        h = 0.5 * (PACK_HEIGHT - PACK_DEPTH)
        strips = np.stack([c - h * e, c + h * e], axis=1)          # (n, 2 points, 2)
        self.rr.send_columns(PACK_PATH, indexes=index,
                             columns=self.rr.LineStrips2D.columns(strips=strips).partition(
                                 np.ones(n, dtype=int)), recording=self.rec)

    def log_straps(self, msgs: list) -> None:
        """Strap forces on the trunk (eqs 6-8) and the resultant pack wrench (eq 9) + arrow."""
        index = self._index(msgs)
        for pl in (STRAPS_PLOT, PACK_FORCE_PLOT, PACK_MOMENT_PLOT):
            self._plot(pl, index, msgs)
        origins = np.zeros((len(msgs), 2))
        for k, m in enumerate(msgs):
            tr = self.trunk_of(m.frame)
            if tr is not None:
                origins[k] = tr[2]
        vectors = np.array([[m.resultant_x, m.resultant_y] for m in msgs],
                           dtype=float) / PACK_N_PER_M
        self.rr.send_columns(PACK_ARROW_PATH, indexes=index,
                             columns=self.rr.Arrows2D.columns(origins=origins, vectors=vectors),
                             recording=self.rec)

    def log_ground(self, msgs: list) -> None:
        """Ground reaction of one foot: vertical and fore-aft series, arrow at the CoP."""
        for foot in ("right", "left"):
            ms = [m for m in msgs if m.foot == foot]
            if not ms:
                continue
            index = self._index(ms)
            self._plot(ground_plot(foot), index, ms)
            origins = np.array([[m.cop_x, m.cop_y] for m in ms], dtype=float)
            vectors = np.array([[m.force_x, m.force_y] for m in ms], dtype=float) / GRF_N_PER_M
            self.rr.send_columns(grf_arrow_path(foot), indexes=index,
                                 columns=self.rr.Arrows2D.columns(origins=origins,
                                                                  vectors=vectors),
                                 recording=self.rec)

    def log_joint_loads(self, msgs: list) -> None:
        """Hip/knee/ankle joint force (parent on child, N) and moment (N·m), right and left."""
        if self._joint_index is None:
            self._joint_index = {n: i for i, n in enumerate(msgs[0].names)}
        index = self._index(msgs)
        for pl in JOINT_PLOTS:
            self._plot(pl, index, msgs)

    def log_energetics(self, msgs: list) -> None:
        """MEE per completed gait cycle (Aleshinsky; MODEL.md "Energetics"), at the cycle end."""
        rr = self.rr
        for m in msgs:
            self.mee.append((int(m.cycle), float(m.mee_total)))
            self.mee.sort()
            ns = _stamp_ns(m.header.stamp)
            frame = self._frame_of_stamp.get(ns)
            if frame is not None:
                self.rec.set_time(TL_FRAME, sequence=frame)
            else:
                self.rec.disable_timeline(TL_FRAME)
            self.rec.set_time(TL_TIME, duration=np.timedelta64(ns, "ns"))
            self.rec.log(MEE_SERIES_PATH, rr.Scalars(float(m.mee_total)))
            values = np.full(max(c for c, _ in self.mee) + 1, np.nan)
            for c, v in self.mee:
                values[c] = v
            self.rec.log(MEE_BAR_PATH, rr.BarChart(values, color=MEE_COLOUR, widths=0.7))
            self.rec.reset_time()


def log_recording(rec, messages: dict[str, list], *, with_pack: bool | None = None,
                  batch: int = 1000) -> DashboardLogger:
    """Log a whole recording's messages (topic -> list, as ``io.recording.read_recording``
    returns them) with the dashboard's logging functions; kinematics first."""
    if with_pack is None:
        with_pack = bool(messages.get(T_PACK_STATE))
    lg = DashboardLogger(rec, with_pack=with_pack)
    for topic in TOPICS:
        msgs = messages.get(topic) or []
        for i in range(0, len(msgs), batch):
            lg.log(topic, msgs[i:i + batch])
    return lg


# ------------------------------------------------------------------------------ blueprint
def _ts_view(name: str, paths: Iterable[str], *, legend: bool = True):
    import rerun.blueprint as rrb
    rng = [rrb.VisibleTimeRange(TL_TIME, start=rrb.TimeRangeBoundary.cursor_relative(
               seconds=-WINDOW_S), end=rrb.TimeRangeBoundary.cursor_relative()),
           rrb.VisibleTimeRange(TL_FRAME, start=rrb.TimeRangeBoundary.cursor_relative(
               seq=-480), end=rrb.TimeRangeBoundary.cursor_relative())]
    return rrb.TimeSeriesView(name=name, origin="/", contents=[f"/{p}" for p in paths],
                              time_ranges=rng,
                              plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.LeftTop,
                                                         visible=legend))


def blueprint(with_pack: bool = True):
    """The dashboard layout: stick figure + MEE bars | pack panels + ground | hip, knee, ankle."""
    import rerun.blueprint as rrb
    body = rrb.Spatial2DView(
        name="sagittal view (follows the pelvis; GRF 1 m = 1000 N, pack force 1 m = 250 N)",
        origin="/", contents=["/sagittal/**"],
        visual_bounds=rrb.VisualBounds2D(x_range=[-0.85, 0.85], y_range=[-1.9, 0.08]),
        background=(18, 18, 24))
    mee = rrb.BarChartView(name="MEE per completed gait cycle [J] (x: cycle index)",
                           origin=f"/{MEE_BAR_PATH}",
                           plot_legend=rrb.PlotLegend(visible=False))
    left = rrb.Vertical(body, mee, row_shares=[3, 1])
    mid_views = []
    if with_pack:
        mid_views += [_ts_view("strap forces on the trunk [N]", [STRAPS_PLOT.path]),
                      _ts_view("pack resultant force on the trunk [N]", [PACK_FORCE_PLOT.path]),
                      _ts_view("pack moment on the trunk [N·m]", [PACK_MOMENT_PLOT.path]),
                      _ts_view("pack displacement along the trunk [mm]", [PACK_SLIDE_PLOT.path])]
    mid_views.append(_ts_view("ground reaction per foot [N]", [p.path for p in GROUND_PLOTS]))
    middle = rrb.Vertical(*mid_views)
    rows = []
    for j in LEG_JOINTS:
        force, moment = joint_plots(j)
        rows.append(rrb.Horizontal(_ts_view(f"{j} force (parent on child) [N]", [force.path]),
                                   _ts_view(f"{j} moment [N·m]", [moment.path])))
    right = rrb.Vertical(*rows)
    return rrb.Blueprint(rrb.Horizontal(left, middle, right, column_shares=[1.1, 1.0, 1.4]),
                         rrb.TimePanel(timeline=TL_TIME, state="collapsed"),
                         collapse_panels=True)


def new_recording(recording_id: str | None = None):
    """A RecordingStream of this app (not the global one: several may coexist in a process)."""
    import rerun as rr
    return rr.RecordingStream(APP_ID, recording_id=recording_id)
