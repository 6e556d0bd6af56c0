"""Shared vocabulary of the core, in one rclpy-free place: physical constants, the damping
relation of the pack suspension, and the frame status codes.

Every module that needs g, b1 = 2 zeta sqrt(K m), or a frame flag takes it from here, so a
change (another g, another flag bit) is made once.  The status codes are ``IntFlag``
members: they compare equal to the bare integers the ROS messages carry
(``PackState.travel_flags``) and the arrays hold (``IDResult.flags``), so code written against
the integers keeps working.
"""

from __future__ import annotations

import math
from enum import IntFlag

#: Gravitational acceleration of the model (MODEL.md: g = 9.81 m/s^2), m/s^2.
G: float = 9.81


def damping_from_ratio(zeta: float, stiffness: float, mass: float) -> float:
    """Linear damping coefficient b1 = 2 zeta sqrt(K m) [N s/m] of a spring-damper of stiffness
    K [N/m] carrying mass m [kg] at damping ratio zeta (MODEL.md, the paper's Fig. 9 zeta)."""
    return 2.0 * zeta * math.sqrt(stiffness * mass)


def damping_ratio(b1: float, stiffness: float, mass: float) -> float:
    """zeta = b1 / (2 sqrt(K m)), the inverse of :func:`damping_from_ratio` (NaN if K m <= 0)."""
    km = stiffness * mass
    return b1 / (2.0 * math.sqrt(km)) if km > 0 else math.nan


class IDFlag(IntFlag):
    """Per-frame flags of the inverse dynamics (``IDResult.flags``; core/inverse_dynamics.py)."""

    STATES = 1          #: states.valid False or non-finite kinematics (rejected)
    NO_STANCE = 2       #: no foot in stance: flight (rejected)
    CONTACT = 4         #: inconsistent contact / non-finite measured ground (rejected)
    PACK = 8            #: non-finite pack wrench (rejected)
    EVEN_SPLIT = 16     #: solved, double support without a known leading foot: even split


#: The flags that reject a frame (its outputs are NaN).
ID_REJECT_MASK: int = int(IDFlag.STATES | IDFlag.NO_STANCE | IDFlag.CONTACT | IDFlag.PACK)


class PackFlag(IntFlag):
    """Per-frame flags of the pack (``PackResult.flags``, ``PackSample.flags``,
    ``PackState.travel_flags`` on the wire; core/pack.py)."""

    OUT_OF_TRAVEL = 1   #: |u_rel| > travel: the pack left its travel
    TENSILE = 2         #: F_yp < 0: the suspension would have to pull the pack down


__all__ = ["G", "damping_from_ratio", "damping_ratio", "IDFlag", "ID_REJECT_MASK", "PackFlag"]
