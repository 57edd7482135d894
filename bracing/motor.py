"""DC motors and reducers at every joint (Eq. 20-21 of the paper, parameters of Sec. 4.1) and the
voltage law that turns a torque command into the motor voltage (Eq. 25, or a current-controlled
drive); the Python twin of ``src/motor.cpp`` (``motor_torque``, ``current_rate``,
``voltage_law``).

The paper gives motor-side constants (torque constant K_t, rotor inertia I_m, reducer viscosity
d_m) and a reduction ratio k, but not where k enters. The defaults reflect the motor through the
reducer to the joint (see docs/assumptions.md):

* K_m = k K_t      [N·m/A]      joint torque per ampere, and back-EMF per joint rad/s [V·s/rad]
* J_m = k^2 I_m    [kg·m^2]     rotor inertia seen at the joint
* D_m = k^2 d_m    [N·m·s/rad]  reducer viscosity seen at the joint
* K_v = R / K_m    [V/(N·m)]    so that a steady current delivers the commanded torque

Each derived value can be given explicitly instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bracing.errors import InvalidParameter


def _vector(name: str, value: float | list[float] | np.ndarray, n: int,
            positive: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InvalidParameter(f"motor.{name}: need a number or a list of {n} numbers, got {value}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameter(f"motor.{name}: must be finite, got {arr.tolist()}")
    bad = arr <= 0 if positive else arr < 0
    if np.any(bad):
        rule = "> 0" if positive else ">= 0"
        raise InvalidParameter(f"motor.{name}: every value must be {rule}, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class DriveParameters:
    """Per-joint motor and drive constants, all as (n,) arrays.

    Attributes:
        D: joint viscous friction [N·m·s/rad] (Eq. 11).
        Km: torque constant at the joint [N·m/A], also back-EMF constant [V·s/rad] (Eq. 20-21).
        R: armature resistance [ohm] (Eq. 21).
        L: armature inductance [H] (Eq. 21).
        Jm: rotor inertia at the joint [kg·m^2] (Eq. 20).
        Dm: reducer viscous friction at the joint [N·m·s/rad] (Eq. 20).
        Kv: torque-to-voltage gain [V/(N·m)] (Eq. 25, 31).
    """

    D: np.ndarray
    Km: np.ndarray
    R: np.ndarray
    L: np.ndarray
    Jm: np.ndarray
    Dm: np.ndarray
    Kv: np.ndarray
    inv_L: np.ndarray = field(init=False, repr=False)
    D_total: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inv_L", 1.0 / self.L)
        object.__setattr__(self, "D_total", self.D + self.Dm)

    @property
    def n(self) -> int:
        return int(self.D.shape[0])

    @classmethod
    def from_paper(
        cls,
        n: int,
        D: float | list[float] = 2.9,
        Kt: float | list[float] = 0.2,
        R: float | list[float] = 0.6,
        L: float | list[float] = 0.1,
        Im: float | list[float] = 1.64e-4,
        k: float | list[float] = 3.0,
        dm: float | list[float] = 0.1,
        Km: float | list[float] | None = None,
        Jm: float | list[float] | None = None,
        Dm: float | list[float] | None = None,
        Kv: float | list[float] | None = None,
    ) -> DriveParameters:
        """Build from the motor-side constants of Sec. 4.1 (the defaults are the paper's values).

        Args:
            n: number of joints.
            D: joint viscous friction [N·m·s/rad].
            Kt: motor torque constant [N·m/A].
            R: resistance [ohm].
            L: inductance [H].
            Im: rotor inertia [kg·m^2].
            k: reduction ratio [-].
            dm: reducer viscous friction, motor side [N·m·s/rad].
            Km, Jm, Dm, Kv: explicit joint-side values that replace the defaults above.
        """
        Dv = _vector("D", D, n, positive=False)
        Ktv = _vector("Kt", Kt, n, positive=True)
        Rv = _vector("R", R, n, positive=True)
        Lv = _vector("L", L, n, positive=True)
        Imv = _vector("Im", Im, n, positive=False)
        kv = _vector("k", k, n, positive=True)
        dmv = _vector("dm", dm, n, positive=False)
        Kmv = kv * Ktv if Km is None else _vector("Km", Km, n, positive=True)
        Jmv = kv**2 * Imv if Jm is None else _vector("Jm", Jm, n, positive=False)
        Dmv = kv**2 * dmv if Dm is None else _vector("Dm", Dm, n, positive=False)
        Kvv = Rv / Kmv if Kv is None else _vector("Kv", Kv, n, positive=True)
        return cls(D=Dv, Km=Kmv, R=Rv, L=Lv, Jm=Jmv, Dm=Dmv, Kv=Kvv)

    def current_rate(self, v: np.ndarray, i: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """di/dt [A/s] from Eq. 21: L di/dt = v - R i - K_m dtheta."""
        return (v - self.R * i - self.Km * dtheta) * self.inv_L

    def torque(self, i: np.ndarray) -> np.ndarray:
        """Joint torque K_m i [N·m] of Eq. 20."""
        return self.Km * i


@dataclass(frozen=True)
class VoltageLaw:
    """How the commanded joint torque tau [N·m] becomes the motor voltage v [V].

    With ``current_gain`` 0 it is Eq. 25 of the paper, v = K_v tau: the drive is voltage
    controlled and the current follows with the electrical lag L/R and the back-EMF. With a gain
    K_i > 0 it is a current-controlled drive (the torque source Eq. 23 assumes): the back-EMF is
    fed forward and the current error fed back,
        v = K_v tau + K_m dtheta + K_i (tau / K_m - i),
    so that i follows tau / K_m with the time constant L / (R + K_i). Then v is clipped at the
    voltage limit when the limits saturate.

    Attributes:
        Kv: (n,) torque-to-voltage gain [V/(N·m)].
        Km: (n,) torque constant [N·m/A] (back-EMF [V·s/rad]).
        current_gain: (n,) K_i [V/A], >= 0.
        voltage_limit: (n,) |v| limit [V] to clip at, or None.
    """

    Kv: np.ndarray
    Km: np.ndarray
    current_gain: np.ndarray
    voltage_limit: np.ndarray | None = None
    _current_loop: bool = field(init=False, repr=False, compare=False)
    _lower: np.ndarray | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_current_loop", bool(np.any(self.current_gain > 0)))
        object.__setattr__(self, "_lower", None if self.voltage_limit is None
                           else -np.asarray(self.voltage_limit, dtype=float))

    @property
    def current_loop(self) -> bool:
        """A current-controlled drive (some K_i > 0)."""
        return self._current_loop

    @property
    def lower_limit(self) -> np.ndarray | None:
        """-``voltage_limit`` [V], or None without a clip."""
        return self._lower

    def voltage(self, tau: np.ndarray, dtheta: np.ndarray, i: np.ndarray) -> np.ndarray:
        """v [V] for the torque command tau [N·m] at joint rates dtheta [rad/s], currents i [A]."""
        v = self.Kv * tau
        if self._current_loop:
            v = v + self.Km * dtheta + self.current_gain * (tau / self.Km - i)
        lower, upper = self._lower, self.voltage_limit
        if lower is None or upper is None:
            return v
        return np.minimum(np.maximum(v, lower), upper)       # np.clip's values, faster
