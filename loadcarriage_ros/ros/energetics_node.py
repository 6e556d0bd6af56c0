"""Energetics node: accumulates joint power and publishes the mechanical energy expenditure of
every completed gait cycle (core.energetics.MeeAccumulator; Aleshinsky MEE).

in:  /loadcarriage/joint_loads   JointLoads
     /loadcarriage/gait_events   GaitEvent (heel strikes of ``cycle_foot`` bound the cycles)
out: /loadcarriage/energetics    GaitCycleEnergetics (one per cycle)
"""

from __future__ import annotations

from ..core.errors import DataError
from ..core.pipeline import CycleEnergetics, CycleInput, CycleParams
from . import convert
from .common import T_ENERGETICS, T_GAIT_EVENTS, T_JOINT_LOADS, GraphNode


class EnergeticsNode(GraphNode):
    """Message conversion around one core stage, ``core.pipeline.CycleEnergetics`` (heel
    strikes of ``gait.cycle_foot`` close the cycles of the MEE), as StreamingPipeline runs it."""

    def __init__(self, cycle_foot: str = "r", *, id_node: str = "inverse_dynamics",
                 kinematics_node: str = "kinematics", name: str = "energetics", **kw):
        super().__init__(name, role="energetics", **kw)
        from loadcarriage_ros.msg import GaitCycleEnergetics, GaitEvent, JointLoads
        from .common import PIPELINE_PARAMS
        _, desc, choices = PIPELINE_PARAMS["gait.cycle_foot"]
        cycle_foot = self.param("gait.cycle_foot", str(cycle_foot), desc, choices=choices)
        self.cycle_foot = cycle_foot
        self.stage = CycleEnergetics(CycleParams(cycle_foot))
        self.n_cycles = 0               # cycles published (only the last is kept: bounded memory)
        self.last_cycle = None
        self.pub = self.output(T_ENERGETICS, GaitCycleEnergetics)
        self.input(T_JOINT_LOADS, JointLoads, self.on_loads, id_node)
        self.input(T_GAIT_EVENTS, GaitEvent, self.on_event, kinematics_node)

    @property
    def joint_names(self) -> tuple[str, ...]:
        acc = self.stage.acc
        return tuple(acc.joint_names or ()) if acc is not None else ()

    def _step(self, x: CycleInput, what: str) -> None:
        try:
            cycles = self.stage.step(x)
        except DataError as exc:
            self.rejected += 1
            self.get_logger().warning(f"{what}: {exc}")
            return
        for cycle in cycles:
            self.send(self.pub, convert.cycle_to_msg(cycle, self.n_cycles, self.joint_names))
            self.n_cycles += 1
            self.last_cycle = cycle

    def on_loads(self, msg) -> None:
        t, power = convert.joint_power_from_msg(msg)
        self._step(CycleInput(t, power, joint_names=tuple(msg.names)), f"frame {msg.frame}")

    def on_event(self, msg) -> None:
        ev = convert.event_from_msg(msg)
        self._step(CycleInput(events=(ev,)), f"gait event at {ev.t:.3f} s")

    def status_values(self):
        return {"cycles": self.n_cycles,
                "last MEE (J)": round(self.last_cycle.total, 2) if self.last_cycle else "none"}
