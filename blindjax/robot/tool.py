"""What is mounted on the flange: the payload and the tool centre point (TCP).

A real UR10e must be told both (PolyScope: Installation > General > Payload and TCP); its
own safety functions (collision detection, force limits) and its reported TCP pose use them.
blindjax reads what the controller reports and refuses to move when it differs from what the
scene file declares (`blindjax.hardware.preflight`); the momentum observer then models the
declared payload as a point mass on the last link (`blindjax.robot.dynamics.add_payload`), and
the workspace check follows the TCP point as well as the joint origins.

    Tool()                                   # a bare flange: 0 kg, the TCP at the flange
    Tool(payload_kg=1.2, cog=(0, 0, 0.05), tcp=(0, 0, 0.15, 0, 0, 0))

payload_kg: mass (kg, >= 0). cog: (3,) its centre of gravity in the flange frame (m; the
flange frame is DH frame 6, UR's `tool0`). tcp: (6,) the TCP in the flange frame: x, y, z (m)
and a rotation vector rx, ry, rz (rad), as PolyScope and ur-rtde's getTCPOffset give it.
The tool's shape is not in the collision model: the planner and the scene check see a bare arm.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from blindjax.errors import config_error

MAX_OFFSET_M = 1.0
"""Largest CoG or TCP distance from the flange accepted (m): anything beyond is a typo."""


def _vector(name: str, value, n: int) -> tuple[float, ...]:
    arr = np.asarray(value, np.float64)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise config_error(name, value, f"{n} finite numbers")
    return tuple(float(x) for x in arr)


@dataclasses.dataclass(frozen=True)
class Tool:
    """The flange's payload and TCP (module docstring)."""

    payload_kg: float = 0.0
    cog: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tcp: tuple[float, float, float, float, float, float] = (0.0,) * 6

    def __post_init__(self):
        mass = float(self.payload_kg)
        if not (np.isfinite(mass) and mass >= 0):
            raise config_error("payload_kg", self.payload_kg, "a finite mass >= 0 kg")
        object.__setattr__(self, "payload_kg", mass)
        object.__setattr__(self, "cog", _vector("cog", self.cog, 3))
        object.__setattr__(self, "tcp", _vector("tcp", self.tcp, 6))
        for name, point in (("cog", self.cog), ("tcp", self.tcp[:3])):
            if np.linalg.norm(point) > MAX_OFFSET_M:
                raise config_error(name, getattr(self, name),
                                   f"within {MAX_OFFSET_M} m of the flange")

    @property
    def bare(self) -> bool:
        """No payload and the TCP at the flange."""
        return self.payload_kg == 0.0 and not any(self.tcp)


__all__ = ["MAX_OFFSET_M", "Tool"]
