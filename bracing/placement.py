"""Online brace placement: the brace target follows the energy-optimal position for the payload
the controller believes it carries (the paper's future work, Sec. 5); the Python twin of
``src/placement.cpp`` (``placement_target``, ``placement_rate``).

The map T(m) gives the optimal brace target for a payload m [kg] (from an optimal-brace map,
interpolated at the run's circle centre): linear between its payload samples, clamped outside.
The target b is a state that moves towards T(m_hat) with a first-order lag and a speed limit,
    u = (T(m_hat) - b) / tau_b,   db/dt = u min(1, v_max / |u|),
so the brace slides along its surface (both b and T lie on it) under force control while the
hand keeps drawing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bracing.errors import InvalidParameter


@dataclass(frozen=True)
class PlacementMap:
    """T(m) of one brace point.

    Attributes:
        payload_kg: increasing payloads (m,) [kg].
        targets_m: brace targets (m, 3) [m], one per payload.
    """

    payload_kg: np.ndarray
    targets_m: np.ndarray

    def __post_init__(self) -> None:
        m = np.asarray(self.payload_kg, dtype=float).reshape(-1)
        t = np.asarray(self.targets_m, dtype=float).reshape(-1, 3)
        if len(m) < 1 or len(t) != len(m) or np.any(np.diff(m) <= 0) or not (
                np.all(np.isfinite(m)) and np.all(np.isfinite(t))):
            raise InvalidParameter("placement map: need increasing payloads [kg] and one finite "
                                   "target [m] per payload")
        object.__setattr__(self, "payload_kg", m)
        object.__setattr__(self, "targets_m", t)

    def target(self, payload_kg: float) -> np.ndarray:
        """T(m) (3,) [m]: linear in m, clamped at the ends of the map (np.interp's arithmetic,
        for the three coordinates at once)."""
        m, T = self.payload_kg, self.targets_m
        x = float(payload_kg)
        if math.isnan(x):
            return np.full(3, np.nan)
        if x <= m[0]:
            return T[0].copy()
        if x >= m[-1]:
            return T[-1].copy()
        j = int(np.searchsorted(m, x, side="right")) - 1          # m[j] <= x < m[j + 1]
        if x == m[j]:
            return T[j].copy()
        slope = (T[j + 1] - T[j]) / (m[j + 1] - m[j])
        return slope * (x - m[j]) + T[j]


def placement_rate(b: np.ndarray, goal: np.ndarray, time_constant_s: float,
                speed_mps: float) -> np.ndarray:
    """db/dt [m/s]: first-order lag towards ``goal`` [m] with speed limit ``speed_mps``."""
    u = (goal - b) / time_constant_s
    speed = math.sqrt(float(u.dot(u)))      # |u|, as np.linalg.norm computes it
    return u if speed <= speed_mps else u * (speed_mps / speed)
