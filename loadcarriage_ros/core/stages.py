"""The stage protocol: one shape for every streaming stage of the core.

A stage turns a stream of inputs into a stream of outputs, one ``step`` per input::

    stage = SomeStage.from_params(params)        # params: a frozen dataclass, defaults held once
    out = stage.step(x)                           # one input -> that input's output
    tail = stage.flush()                          # end of data: outputs still held back (list)
    snap = stage.state                            # a named state dataclass (a snapshot)
    same = SomeStage.from_state(params, snap)     # a fresh stage continuing from the snapshot

* ``params`` (attribute): a frozen, validated dataclass; the defaults live in its fields and
  nowhere else.  Model constants (a PackModel, a body) belong to the params; the per-stream
  mutable part is the state (the Model/Data split of Pinocchio: the model is built once and
  shared, the data belongs to one stream).
* ``step(x)``: the stage's output for input x, computed by the same kernel as the batch form
  (tested step by step against it).  A stage that answers later than its input (a lag) returns
  what fell due.
* ``flush()``: the outputs still held when the data ends, as a list (``[]`` for stages that
  never hold anything back); counts what cannot be completed.
* ``state`` / ``from_state(params, state)``: continuing from a snapshot gives the same outputs
  as never having stopped (tested per stage).  The snapshot shares nothing mutable with the
  stage it came from.

The stages of this module's protocol (core): :class:`core.screening.FrameScreen` (jump
screening: ``ScreenParams`` / ``ScreenState``, input ``RawFrame``), :class:`core.pack.
PackIntegrator` (pack, eqs 4-9: ``PackParams`` / ``PackState``, input ``TrunkSample``),
:class:`core.inverse_dynamics.InverseDynamicsStream` (eqs 1, 3: ``IDOptions`` / ``DsMemory``;
its Model/Data split is ``IDModel`` / ``IDData``), :class:`core.energetics.MeeAccumulator`
(MEE: ``MeeParams`` / ``MeeState``, input ``MeeSample``), :class:`core.kinematics.
KinematicsStage` (fixed-lag kinematics: ``KinematicsParams`` / ``KinematicsState``, input
``RawFrame``, output the N = 1 rows that fell due), :class:`core.gait.GaitDetector` (gait events:
``GaitParams`` / ``DetectorState``, input ``FootSample``), :class:`core.gait.ContactTracker`
(contact: ``ContactParams`` / ``ContactTrackerState``, output ``ContactStep``), and the composite
stages of core/pipeline.py that the graph's nodes call (``KinematicsContact``: screening +
kinematics + contact, the kinematics node; ``FrameDynamics``: the frame's parts joined by stamp
(``FrameJoin``) -> inverse dynamics, the inverse-dynamics node; ``CycleEnergetics``: heel strikes
close the cycles of the MEE, the energetics node).  Older call shapes (``step`` with scalars, ``close_cycle``, ``update``) remain
as thin wrappers of these.

Stages whose internals are tuned for speed (the kinematics' filter runs, the gait detector's
buffers) snapshot generically: :class:`AttrState` holds deep copies of the instance's mutable
attributes (not its shared, immutable parameters nor its bound callables), and
:func:`restore_attrs` loads them into a stage freshly built from the same params.
"""

from __future__ import annotations

import copy
import dataclasses
import types
from typing import Any, Iterable, Mapping, Protocol, TypeVar, runtime_checkable

In = TypeVar("In", contravariant=True)
Out = TypeVar("Out", covariant=True)


@runtime_checkable
class Stage(Protocol[In, Out]):
    """What every streaming stage offers (module docstring)."""

    params: Any

    def step(self, x: In) -> Out: ...

    def flush(self) -> list: ...

    @property
    def state(self) -> Any: ...


def run_stage(stage: Stage, inputs: Iterable) -> tuple[list, list]:
    """Feed every input to ``stage.step``, then ``flush``: (outputs per input, flushed)."""
    outs = [stage.step(x) for x in inputs]
    return outs, stage.flush()


def field_defaults(cls, keys: Iterable[str] | None = None) -> dict[str, Any]:
    """The defaults of a params dataclass's fields (those with a default; ``keys`` picks and
    orders them): what config/pipeline.yaml's built-in defaults are read from, so that a
    default is written once, in its stage's params."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:   # type: ignore[misc]
            out[f.name] = f.default_factory()                # type: ignore[misc]
    if keys is None:
        return out
    return {k: out[k] for k in keys}


@dataclasses.dataclass(frozen=True, eq=False)
class AttrState:
    """A generic stage snapshot: deep copies of the stage's mutable attributes, by name.

    Taken by :func:`capture_attrs`, loaded by :func:`restore_attrs` into a stage built fresh
    from the same params; the snapshot shares nothing mutable with either stage (both copy), so
    stepping the stage, or the one restored from it, leaves the snapshot as it was."""

    attrs: Mapping[str, Any]

    def __post_init__(self) -> None:
        object.__setattr__(self, "attrs", types.MappingProxyType(dict(self.attrs)))


def _kept(name: str, value: Any, shared: frozenset) -> bool:
    return name not in shared and not isinstance(
        value, (types.FunctionType, types.MethodType, types.BuiltinFunctionType))


def capture_attrs(obj: Any, shared: Iterable[str] = ()) -> dict[str, Any]:
    """Deep copies (one memo: references between them are kept) of ``obj``'s attributes, except
    the ``shared`` ones (the params and what is built from them alone) and callables (closures
    rebuilt by the constructor)."""
    sh = frozenset(shared)
    return copy.deepcopy({k: v for k, v in vars(obj).items() if _kept(k, v, sh)})


def restore_attrs(obj: Any, state: AttrState) -> Any:
    """Load a snapshot's attributes (copied again) into ``obj``; returns ``obj``."""
    vars(obj).update(copy.deepcopy(dict(state.attrs)))
    return obj


__all__ = ["Stage", "run_stage", "field_defaults", "AttrState", "capture_attrs", "restore_attrs"]
