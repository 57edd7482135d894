"""Controllers of the paper: the bracing controller (Eq. 23-24), the free-arm Jacobian-transpose
controller (Eq. 31, optionally with gravity compensation), the circular hand target (Eq. 26-27)
and the actuator saturation; the Python twin of ``src/control.cpp`` (``circle_target``,
``hand_torque``, ``add_brace_torque``, ``bracing_torque``, ``saturate_torque``). The voltage the
command becomes (Eq. 25) is :class:`bracing.motor.VoltageLaw` in the closed loop; the
``voltage`` methods here are that law without a current loop, for a controller on its own."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bracing.constraint import ForceRelation
from bracing.dynamics import StateTerms
from bracing.errors import InvalidParameter


@dataclass(frozen=True)
class CircleTarget:
    """Hand target on a circle, Eq. 26-27: r_d(t) = c + rho (cos(w t) u + sin(w t) v), w = 2 pi / T.

    Attributes:
        center_m: circle centre c (3,) in the world [m].
        radius_m: rho [m], >= 0.
        period_s: T [s], > 0.
        u, v: orthonormal in-plane axes (3,) [-]; (y, z) for the paper's arm.
    """

    center_m: tuple[float, float, float]
    radius_m: float = 0.2
    period_s: float = 10.0
    u: tuple[float, float, float] = (0.0, 1.0, 0.0)
    v: tuple[float, float, float] = (0.0, 0.0, 1.0)
    _c: np.ndarray = field(init=False, repr=False, compare=False)
    _ru: np.ndarray = field(init=False, repr=False, compare=False)
    _rv: np.ndarray = field(init=False, repr=False, compare=False)
    _w: float = field(init=False, repr=False, compare=False)
    _xyz: tuple[tuple[float, float, float], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius_m) and self.radius_m >= 0):
            raise InvalidParameter(f"target.radius_m: must be >= 0 m, got {self.radius_m}")
        if not (np.isfinite(self.period_s) and self.period_s > 0):
            raise InvalidParameter(f"target.period_s: must be > 0 s, got {self.period_s}")
        object.__setattr__(self, "_c", np.asarray(self.center_m, dtype=float))
        object.__setattr__(self, "_ru", self.radius_m * np.asarray(self.u, dtype=float))
        object.__setattr__(self, "_rv", self.radius_m * np.asarray(self.v, dtype=float))
        object.__setattr__(self, "_w", 2.0 * math.pi / self.period_s)
        # (c, rho u, rho v) per coordinate, for position()
        object.__setattr__(self, "_xyz", tuple(zip(self._c.tolist(), self._ru.tolist(),
                                                   self._rv.tolist(), strict=True)))

    @classmethod
    def from_vectors(cls, center: np.ndarray, rho_u: np.ndarray, rho_v: np.ndarray,
                     omega: float) -> CircleTarget:
        """The circle c + cos(w t) rho_u + sin(w t) rho_v (rho_u, rho_v orthogonal, of equal
        length rho) [m], w [rad/s] > 0."""
        radius = float(np.linalg.norm(rho_u))
        u = np.asarray(rho_u, float) / radius if radius > 0 else np.array([1.0, 0.0, 0.0])
        v = np.asarray(rho_v, float) / radius if radius > 0 else np.array([0.0, 1.0, 0.0])
        return cls(tuple(np.asarray(center, float)), radius, 2.0 * math.pi / omega,
                   tuple(u), tuple(v))

    @property
    def omega(self) -> float:
        """w = 2 pi / T [rad/s]."""
        return self._w

    @property
    def per_axis(self) -> tuple[tuple[float, float, float], ...]:
        """(c, rho u, rho v) [m] of each world axis x, y, z, as floats."""
        return self._xyz

    @property
    def center(self) -> np.ndarray:
        """c (3,) [m]."""
        return self._c

    @property
    def rho_u(self) -> np.ndarray:
        """rho u (3,) [m]."""
        return self._ru

    @property
    def rho_v(self) -> np.ndarray:
        """rho v (3,) [m]."""
        return self._rv

    def position(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(r_d [m], dr_d/dt [m/s]) at time t [s] (Eq. 26-27)."""
        w = self._w
        c, s = math.cos(w * t), math.sin(w * t)
        # per coordinate in floats: numpy's operations on the (3,) vectors, one by one
        return (np.array([x + c * u + s * v for x, u, v in self._xyz]),
                np.array([w * (c * v - s * u) for _, u, v in self._xyz]))

    def reference(self, t: float) -> np.ndarray:
        """r_d [m] at time t [s] (Eq. 26; the first of :meth:`position`, its arithmetic)."""
        w = self._w
        c, s = math.cos(w * t), math.sin(w * t)
        return np.array([x + c * u + s * v for x, u, v in self._xyz])

    def errors(self, t: float, r: np.ndarray, rdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r_d - r [m], dr_d/dt - rdot [m/s]) at time t [s] for a point at r (3,) [m] moving at
        rdot (3,) [m/s]: the tracking errors of Eq. 24 and 31 (:meth:`position`'s arithmetic)."""
        w = self._w
        c, s = math.cos(w * t), math.sin(w * t)
        return (np.array([x + c * u + s * v - p for (x, u, v), p in
                          zip(self._xyz, r.tolist(), strict=True)]),
                np.array([w * (c * v - s * u) - p for (_, u, v), p in
                          zip(self._xyz, rdot.tolist(), strict=True)]))

    def points(self, count: int = 96) -> np.ndarray:
        """``count`` points around the circle (count, 3) [m]."""
        phi = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
        return self._c + np.outer(np.cos(phi), self._ru) + np.outer(np.sin(phi), self._rv)


class HandTask:
    """The hand term of Eq. 24: J_4^T [K_p4 (r_d4 - r_4) + K_d4 (dr_d4 - dr_4)].

    Args:
        target: the circle to track.
        Kp, Kd: gain matrices (3, 3) [N/m], [N·s/m] that hold the task-axis selection.
    """

    def __init__(self, target: CircleTarget, Kp: np.ndarray, Kd: np.ndarray) -> None:
        self.target = target
        self.Kp = np.asarray(Kp, dtype=float).reshape(3, 3)
        self.Kd = np.asarray(Kd, dtype=float).reshape(3, 3)

    def torque(self, t: float, st: StateTerms) -> np.ndarray:
        """The hand term of Eq. 24 (and Eq. 31) [N·m] at time t [s]."""
        err, rate = self.target.errors(t, st.hand, st.hand_vel)
        return st.J_hand.T.dot(self.Kp.dot(err) + self.Kd.dot(rate))


@dataclass(frozen=True)
class Saturation:
    """Actuator limits applied to the command (the ``saturate`` limit policy).

    Attributes:
        effort_Nm: |tau_j| limits (n,) [N·m] (inf: none).
        voltage_V: |v_j| limits (n,) [V] (inf: none).
    """

    effort_Nm: np.ndarray
    voltage_V: np.ndarray

    def torque(self, tau: np.ndarray) -> np.ndarray:
        return clip(tau, self.effort_Nm)

    def voltage(self, v: np.ndarray) -> np.ndarray:
        return clip(v, self.voltage_V)


def clip(x: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """x clipped to [-limit, limit] elementwise (np.clip's values, a third of its overhead)."""
    return np.minimum(np.maximum(x, -limit), limit)


def bracing_torque(rel: ForceRelation, Cq: np.ndarray, fn_desired: np.ndarray, p: np.ndarray,
                   weighted: bool = False) -> np.ndarray:
    """tau of Eq. 23 [N·m] for the relation A f_n = a - B tau, f_nd [N] and the null-space input
    p [N·m] of Eq. 24.

    Moore-Penrose: tau = B^+ (a - A f_nd) + (I - B^+ B) p, B^+ = B^T (B B^T)^-1. With the
    inertia-weighted inverse B^# = M B^T (B M B^T)^-1 = C_q^T M_c^-1 (since B = C_q M^-1):
    tau = C_q^T M_c^-1 (a - A f_nd - B p) + p. Both satisfy B tau = a - A f_nd (Eq. 1 at
    f_n = f_nd); B^#'s force term loads the joints in proportion to how they move the brace
    points (C_q^T), not to how light they are (B^T = M^-1 C_q^T).
    """
    rhs = rel.a - rel.A.dot(fn_desired) - rel.B.dot(p)
    one = len(rhs) == 1
    if weighted:
        lam = rhs / rel.Mc[0, 0] if one else np.linalg.solve(rel.Mc, rhs)
        return Cq.T.dot(lam) + p
    BBt = rel.B.dot(rel.B.T)
    B_pinv = rel.B.T / BBt[0, 0] if one else rel.B.T.dot(np.linalg.inv(BBt))
    return B_pinv.dot(rhs) + p


class BracingController:
    """Eq. 23-25: v = K_v [B^+ (a - A f_nd) + (I - B^+ B) p], p of Eq. 24.

    The brace term of Eq. 24 generalises J~_2y^T [K_p2y (y_d2 - y_2) + K_d2y (dy_d2 - dy_2)] to
    every brace point: the error of its position within the surface plane (and within the task
    plane for planar arms), pulled through its position Jacobian.

    Args:
        hand: the hand task.
        fn_desired: f_nd (p,) [N] (Eq. 28).
        brace_Kp, brace_Kd: (p, 3, 3) K_p2y, K_d2y folded into the projection onto the
            controlled brace directions [N/m], [N·s/m].
        Kv: torque-to-voltage gain (n,) [V/(N·m)].
        weighted: use the inertia-weighted inverse C_q^T M_c^-1 of B instead of the paper's
            Moore-Penrose B^+ (see :meth:`torque`).
        saturation: actuator limits to clip the command at, or None.
    """

    def __init__(self, hand: HandTask, fn_desired: np.ndarray, brace_Kp: np.ndarray,
                 brace_Kd: np.ndarray, Kv: np.ndarray, weighted: bool = False,
                 saturation: Saturation | None = None) -> None:
        self.hand = hand
        self.weighted = bool(weighted)
        self.fn_desired = np.asarray(fn_desired, dtype=float)
        self.brace_Kp = np.asarray(brace_Kp, dtype=float).reshape(-1, 3, 3)
        self.brace_Kd = np.asarray(brace_Kd, dtype=float).reshape(-1, 3, 3)
        self._no_rates = np.zeros((len(self.brace_Kp), 3))
        self.Kv = np.asarray(Kv, dtype=float)
        self.saturation = saturation

    def p_term(self, t: float, st: StateTerms, targets: np.ndarray,
               target_rates: np.ndarray | None = None) -> np.ndarray:
        """p of Eq. 24 [N·m] for brace targets (p, 3) [m] moving at ``target_rates`` [m/s]."""
        b = st.brace
        assert b is not None
        rates = self._no_rates if target_rates is None else target_rates
        p = self.hand.torque(t, st)
        Kp, Kd, r, rdot, J = self.brace_Kp, self.brace_Kd, b.r, b.rdot, b.J
        for k in range(len(targets)):
            force = Kp[k].dot(targets[k] - r[k]) + Kd[k].dot(rates[k] - rdot[k])
            p = p + J[k].T.dot(force)
        return p

    def torque(self, t: float, st: StateTerms, targets: np.ndarray,
               target_rates: np.ndarray | None = None) -> np.ndarray:
        """tau of Eq. 23 [N·m] (:func:`bracing_torque`), clipped by the saturation if any."""
        rel, b = st.relation, st.brace
        assert rel is not None and b is not None
        p = self.p_term(t, st, targets, target_rates)
        tau = bracing_torque(rel, b.Cq, self.fn_desired, p, self.weighted)
        return tau if self.saturation is None else self.saturation.torque(tau)

    def voltage(self, t: float, st: StateTerms, targets: np.ndarray,
                target_rates: np.ndarray | None = None) -> np.ndarray:
        """v of Eq. 25 [V]."""
        v = self.Kv * self.torque(t, st, targets, target_rates)
        return v if self.saturation is None else self.saturation.voltage(v)


class FreeController:
    """Eq. 31: v = K_v J_4^T [K_p4 (r_d4 - r_4) + K_d4 (dr_d4 - dr_4)], the Jacobian-transpose
    law the bracing controller reduces to when B = 0; with ``gravity_compensation`` it adds the
    arm's gravity torque, v = K_v (J_4^T [...] + g(q)) (a fair free baseline)."""

    def __init__(self, hand: HandTask, Kv: np.ndarray, gravity_compensation: bool = False,
                 saturation: Saturation | None = None) -> None:
        self.hand = hand
        self.Kv = np.asarray(Kv, dtype=float)
        self.gravity_compensation = bool(gravity_compensation)
        self.saturation = saturation

    def torque(self, t: float, st: StateTerms) -> np.ndarray:
        tau = self.hand.torque(t, st)
        if self.gravity_compensation:
            assert st.g is not None, "evaluate the terms with gravity=True"
            tau = tau + st.g
        return tau if self.saturation is None else self.saturation.torque(tau)

    def voltage(self, t: float, st: StateTerms) -> np.ndarray:
        v = self.Kv * self.torque(t, st)
        return v if self.saturation is None else self.saturation.voltage(v)
