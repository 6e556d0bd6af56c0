"""Pack-dynamics node: integrates the backpack suspension online from the trunk motion
(core.pack.PackIntegrator, eqs 4-9) and splits its load into strap forces.

in:  /loadcarriage/kinematics   SegmentKinematics (filtered)
out: /loadcarriage/pack/state   PackState
     /loadcarriage/pack/wrench  geometry_msgs/WrenchStamped (pack on trunk, at the trunk COM,
                                REP-103 lab frame)
     /loadcarriage/pack/straps  StrapForces
"""

from __future__ import annotations

from ..core.errors import LoadCarriageError
from ..core.pack import PackIntegrator, PackModel, pack_frame
from . import convert
from .common import T_KINEMATICS, T_PACK_STATE, T_PACK_STRAPS, T_PACK_WRENCH, GraphNode


#: the pack model as ROS parameters (config/pack.yaml's sections and keys; linear stiffness and
#: damping as a1 [N/m] and b1 [N s/m], which pack.yaml also accepts) -> (description, range,
#: changeable at run time). Suspension and strap geometry may change while walking (an A/B
#: comparison of suspensions); mass, inertia and COM offsets are the load itself: read-only.
PACK_PARAMS: dict[str, tuple] = {
    "pack.mass": ("pack mass m_p, kg", (1e-3, 1000.0), False),
    "pack.inertia": ("pack moment of inertia about its COM, kg m^2", (0.0, 1000.0), False),
    "pack.d_x": ("pack COM offset normal to the trunk (< 0 behind), m", (-2.0, 2.0), False),
    "pack.d_y": ("pack COM offset along the trunk from the trunk COM, m", (-2.0, 2.0), False),
    "suspension.K0": ("reference stiffness K0, N/m", (1e-6, 1e9), True),
    "suspension.a1": ("linear stiffness a1 = K = k K0, N/m", (-1e9, 1e9), True),
    "suspension.a2": ("quadratic elastic term, N/m^2", (-1e12, 1e12), True),
    "suspension.a3": ("cubic elastic term, N/m^3", (-1e15, 1e15), True),
    "suspension.b1": ("linear damping b1, N s/m", (-1e9, 1e9), True),
    "suspension.b2": ("quadratic damping term, N s^2/m^2", (-1e12, 1e12), True),
    "suspension.b3": ("cubic damping term, N s^3/m^3", (-1e15, 1e15), True),
    "suspension.c1": ("added mass, kg (m_p + c1 > 0)", (-1000.0, 1000.0), True),
    "suspension.c2": ("quadratic inertial term, kg/m", (-1e9, 1e9), True),
    "suspension.c3": ("cubic inertial term, kg/m^2", (-1e12, 1e12), True),
    "straps.shoulder_y": ("shoulder strap support along the trunk from its COM, m",
                          (-2.0, 2.0), True),
    "straps.hip_y": ("hip belt support along the trunk from its COM, m", (-2.0, 2.0), True),
    "straps.hip_tangential_share": ("share of the tangential load on the hip belt",
                                    (0.0, 1.0), True),
}


def pack_values(model: PackModel) -> dict[str, float]:
    """``section.key`` values of a PackModel (the defaults the pack node declares)."""
    return {"pack.mass": model.mass, "pack.inertia": model.inertia, "pack.d_x": model.d_x,
            "pack.d_y": model.d_y, "suspension.K0": model.K0, "suspension.a1": model.a1,
            "suspension.a2": model.a2, "suspension.a3": model.a3, "suspension.b1": model.b1,
            "suspension.b2": model.b2, "suspension.b3": model.b3, "suspension.c1": model.c1,
            "suspension.c2": model.c2, "suspension.c3": model.c3,
            "straps.shoulder_y": model.straps.shoulder_y, "straps.hip_y": model.straps.hip_y,
            "straps.hip_tangential_share": model.straps.hip_tangential_share}


def pack_model_from_values(values: dict[str, float], source: str) -> PackModel:
    """The PackModel of ``section.key`` values, validated as pack.yaml is (PackModel.from_dict:
    a ConfigError names the key)."""
    d: dict[str, dict] = {}
    for key, v in values.items():
        sec, k = key.split(".", 1)
        d.setdefault(sec, {})[k] = float(v)
    return PackModel.from_dict(d, source=source)


class PackNode(GraphNode):
    """Parameters: ``pack.substeps``, ``pack.start`` (read-only) and the pack model
    (``PACK_PARAMS``). A run-time change of a suspension or strap parameter (parameter service,
    ``ros2 param set``) takes effect from the next frame the node integrates, keeping the pack's
    state (u, u'); it is refused when the model refuses it, and logged on the control topic
    (recorded) as ``{"event": "parameters", "changes": ..., "from_frame": k}``."""

    def __init__(self, model: PackModel, substeps: int = 4, start: str = "rest", *,
                 upstream: str = "kinematics", name: str = "pack", **kw):
        super().__init__(name, role="pack", **kw)
        from geometry_msgs.msg import WrenchStamped
        from loadcarriage_ros.msg import PackState, SegmentKinematics, StrapForces
        from .common import PIPELINE_PARAMS
        _, d, r = PIPELINE_PARAMS["pack.substeps"]
        substeps = self.param("pack.substeps", int(substeps), d, lo=r[0], hi=r[1])
        _, d, r = PIPELINE_PARAMS["pack.start"]
        start = self.param("pack.start", str(start), d, choices=r)
        values = pack_values(model)
        given = {}
        for key, (desc, (lo, hi), runtime) in PACK_PARAMS.items():
            given[key] = self.param(key, float(values[key]), desc, lo=lo, hi=hi,
                                    read_only=not runtime)   # see apply_runtime_parameters
        if given != values:
            where = f"node {self.get_fully_qualified_name()}: ROS parameters"
            model = pack_model_from_values(given, where)
            self.notes["ros_parameters"] = {k: v for k, v in given.items() if v != values[k]}
        self._values = given
        self.model = model
        self.integrator = PackIntegrator(model, substeps, start)
        self.hardware_id = model.source or "none"
        from .tf_node import frame_prefix
        # the pack wrench acts at the trunk COM: its frame (published on /tf by the TF node)
        self.wrench_frame = self.param("frame_prefix", frame_prefix(self.get_namespace()),
                                       "prefix of this subject's tf frames") + "/trunk_com"
        self._last_frame_in = -1
        self.pub_state = self.output(T_PACK_STATE, PackState)
        self.pub_wrench = self.output(T_PACK_WRENCH, WrenchStamped)
        self.pub_straps = self.output(T_PACK_STRAPS, StrapForces)
        self.input(T_KINEMATICS, SegmentKinematics, self.on_states, upstream)

    def apply_runtime_parameters(self, changes: dict) -> dict:
        """Build the changed model (refused by a ConfigError) and swap it into the integrator
        between two frames; the state (u, u') and the trunk-motion history carry over."""
        values = dict(self._values, **{k: float(v) for k, v in changes.items()})
        model = pack_model_from_values(values, f"node {self.get_fully_qualified_name()}: "
                                               "parameter change")
        self._values = values
        self.model = model
        self.integrator.swap_model(model)
        return {"from_frame": self._last_frame_in + 1,
                "k": round(model.k, 6), "zeta": round(model.zeta, 6)}

    def on_states(self, msg) -> None:
        self._last_frame_in = max(self._last_frame_in, int(msg.frame))
        if not msg.valid:
            self.rejected += 1          # no trunk motion for this frame: no pack output
            return
        try:     # trunk -> pack step -> straps: the core's pack stage, as StreamingPipeline
            sample, straps = pack_frame(self.integrator, convert.states_from_msg(msg),
                                        with_position=True)
        except LoadCarriageError as exc:       # e.g. no trunk segment (DataError)
            self.reject(f"frame {msg.frame}", exc)
            return
        # as CDR bytes (convert.pack_to_cdr = serialize_message of pack_to_msgs); the wrench in
        # REP-103 axes, acting at the trunk COM
        state, wrench, strap_msg = convert.pack_to_cdr(sample, straps, msg.frame,
                                                       self.wrench_frame)
        self.send(self.pub_state, state)
        self.send(self.pub_wrench, wrench)
        self.send(self.pub_straps, strap_msg)

    def status_values(self):
        u, v = self.integrator.state
        return {"u (m)": round(u, 5), "integrated frames": self.integrator.frames,
                "refused frames": self.integrator.rejected,
                "frames out of travel": self.integrator.out_of_travel,      # issue 16
                "frames tensile": self.integrator.tensile}
