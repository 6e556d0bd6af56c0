"""The inputs of a sweep on a bag: frames, zero-phase configuration, base pack, body mass."""

from __future__ import annotations

import math
from dataclasses import replace

from ...core.errors import ConfigError, DataError
from ...core.pack import PackModel
def load_inputs(bag, *, body_mass: float | None = None, pipeline_config=None, pack_config=None,
                K0: float | None = None, position: str | None = None,
                travel: float | None = None, stop_stiffness: float | None = None):
    """(frames, zero-phase PipelineConfig, base PackModel, body mass) of a sweep on a bag.

    Body mass: ``body_mass`` if given, else the bag's ``loadcarriage.body_mass_kg``; the base
    pack (geometry, K0, straps) from ``pack_config`` or ``config/pack.yaml``, K0 overridden by
    ``K0``, its ``position`` convention by ``position`` ("loaded" | "unloaded"), its travel and
    end-stop by ``travel`` (m) and ``stop_stiffness`` (N/m^3). A missing
    bag, a bag without a body mass, or K0 <= 0 raise DataError/ConfigError."""
    from pathlib import Path
    from ...core.pipeline import load_config
    from ...io.bag import read_segment_bag
    from ...io.trial import bag_body_mass

    bag = Path(bag)
    if not bag.exists():
        raise DataError(f"{bag}: no such bag")
    frames = read_segment_bag(bag)
    mass = body_mass if body_mass is not None else bag_body_mass(bag)
    if mass is None:
        raise ConfigError(f"{bag}: no loadcarriage.body_mass_kg in the bag's metadata; give --mass")
    cfg = load_config(pipeline_config, body_mass=mass, pack=None).with_lag(None)
    base = PackModel.from_yaml(pack_config) if pack_config is not None else PackModel.default()
    if K0 is not None:
        if not (isinstance(K0, (int, float)) and math.isfinite(K0) and K0 > 0):
            raise ConfigError(f"K0 = {K0!r}: expected a reference stiffness > 0 N/m")
        base = replace(base, K0=float(K0))
    if position is not None:
        base = replace(base, position=position)     # validated by PackModel
    for key, v in (("travel", travel), ("stop_stiffness", stop_stiffness)):
        if v is not None:
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ConfigError(f"--{key.replace('_', '-')} {v!r}: expected a number")
            base = replace(base, **{key: float(v)})  # range checked by PackModel
    return frames, cfg, base, float(mass)




__all__ = ["load_inputs"]
