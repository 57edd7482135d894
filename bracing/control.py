"""Controllers of the paper: the bracing controller (Eq. 23-24), the free-arm Jacobian-transpose
controller (Eq. 31, optionally with gravity compensation), the circular hand target (Eq. 26-27)
and the actuator saturation; the Python twin of ``src/control.cpp`` (``circle_target``,
``path_target``, ``hand_torque``, ``add_brace_torque``, ``limit_torque``, ``bracing_torque``,
``saturate_torque``). The voltage the command becomes (Eq. 25) is
:class:`bracing.motor.VoltageLaw` in the closed loop; the ``voltage`` methods here are that law
without a current loop, for a controller on its own.

Beyond the paper: a hand target through waypoints (:class:`PathTarget`, a clamped cubic spline
in place of the circle of Eq. 26-27) and joint-limit avoidance in the null space of the task
(:class:`LimitBarrier`, a posture term added to p of Eq. 24); docs/assumptions.md, rows 62-63.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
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


def clamped_spline(times: Sequence[float], points: np.ndarray) -> np.ndarray:
    """The coefficients (w, 4, 3) of the cubic spline through ``points`` (w, 3) [m] at
    ``times`` (w,) [s] (increasing, w >= 2) with zero velocity at both ends (clamped), as
    :class:`PathTarget` evaluates them: piece k (t_k <= t < t_{k+1}, s = t - t_k) is
    r = c0 + c1 s + c2 s^2 + c3 s^3 with (c0, c1, c2, c3) = ``out[k]`` [m, m/s, m/s^2, m/s^3];
    the last row holds the last point (c1 = c2 = c3 = 0).

    The knot velocities m_k solve the tridiagonal system of C^2 continuity,
        m_{k-1} / h_{k-1} + 2 (1 / h_{k-1} + 1 / h_k) m_k + m_{k+1} / h_k
            = 3 (d_{k-1} / h_{k-1}^2 + d_k / h_k^2),   m_0 = m_{w-1} = 0,
    (h_k = t_{k+1} - t_k, d_k = r_{k+1} - r_k), by the Thomas algorithm; each piece is then the
    cubic Hermite of its ends: c2 = (3 d / h - 2 m_k - m_{k+1}) / h, c3 = (m_k + m_{k+1} -
    2 d / h) / h^2.
    """
    t = np.asarray(times, dtype=float)
    r = np.asarray(points, dtype=float).reshape(len(t), 3)
    w = len(t)
    h = np.diff(t)                                  # (w-1,)
    d = np.diff(r, axis=0)                          # (w-1, 3)
    m = np.zeros((w, 3))                            # knot velocities [m/s]
    if w > 2:
        # interior rows k = 1 .. w-2: sub a_k m_{k-1} + diag b_k m_k + super c_k m_{k+1} = rhs_k
        inv = 1.0 / h
        sub, sup = inv[:-1], inv[1:]
        diag = 2.0 * (inv[:-1] + inv[1:])
        rhs = 3.0 * (d[:-1] * (inv[:-1] ** 2)[:, None] + d[1:] * (inv[1:] ** 2)[:, None])
        size = w - 2
        cp, dp = np.zeros(size), np.zeros((size, 3))
        for k in range(size):                        # forward sweep (m_0 = m_{w-1} = 0)
            den = diag[k] - (sub[k] * cp[k - 1] if k > 0 else 0.0)
            cp[k] = sup[k] / den
            dp[k] = (rhs[k] - (sub[k] * dp[k - 1] if k > 0 else 0.0)) / den
        for k in range(size - 1, -1, -1):            # back substitution
            m[k + 1] = dp[k] - (cp[k] * m[k + 2] if k + 1 < size else 0.0)
    out = np.zeros((w, 4, 3))
    slope = d / h[:, None]
    out[:-1, 0] = r[:-1]
    out[:-1, 1] = m[:-1]
    out[:-1, 2] = (3.0 * slope - 2.0 * m[:-1] - m[1:]) / h[:, None]
    out[:-1, 3] = (m[:-1] + m[1:] - 2.0 * slope) / (h * h)[:, None]
    out[-1, 0] = r[-1]
    return out


@dataclass(frozen=True, eq=False)
class PathTarget:
    """A hand target through waypoints (beyond the paper, in place of Eq. 26-27): the clamped
    cubic spline of :func:`clamped_spline`, r_d, dr_d/dt and d^2 r_d/dt^2 continuous, at rest at
    the first and last waypoint, held at the first before its time and at the last after it.

    Attributes:
        times_s: the waypoints' times (w,) [s], increasing.
        coeffs: (w, 4, 3) the pieces' coefficients [m, m/s, m/s^2, m/s^3] (the last: a hold).
    """

    times_s: tuple[float, ...]
    coeffs: np.ndarray
    _t: list[float] = field(init=False, repr=False)
    _c: list[tuple[tuple[float, float, float, float], ...]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        c = np.asarray(self.coeffs, dtype=float)
        if len(self.times_s) < 2 or c.shape != (len(self.times_s), 4, 3):
            raise InvalidParameter(f"target: need >= 2 times and coefficients (w, 4, 3), got "
                                   f"{len(self.times_s)} times and {c.shape}")
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "_t", [float(x) for x in self.times_s])
        # per piece, per axis (c0, c1, c2, c3) as floats, for the evaluations below
        object.__setattr__(self, "_c", [tuple(tuple(float(v) for v in c[k, :, a])
                                              for a in range(3)) for k in range(len(c))])

    @classmethod
    def through(cls, times: Sequence[float], points: np.ndarray) -> PathTarget:
        """The clamped spline through ``points`` (w, 3) [m] at ``times`` (w,) [s]."""
        return cls(tuple(float(x) for x in times), clamped_spline(times, points))

    def _piece(self, t: float) -> tuple[tuple[tuple[float, float, float, float], ...], float]:
        """The coefficients of the piece that holds t [s] and s = t - t_k >= 0 [s]."""
        k = max(bisect.bisect_right(self._t, t) - 1, 0)
        return self._c[k], max(t - self._t[k], 0.0)

    def position(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(r_d [m], dr_d/dt [m/s]) at time t [s]."""
        piece, s = self._piece(t)
        return (np.array([c0 + s * (c1 + s * (c2 + s * c3)) for c0, c1, c2, c3 in piece]),
                np.array([c1 + s * (2.0 * c2 + s * (3.0 * c3)) for _, c1, c2, c3 in piece]))

    def reference(self, t: float) -> np.ndarray:
        """r_d [m] at time t [s] (the first of :meth:`position`, its arithmetic)."""
        piece, s = self._piece(t)
        return np.array([c0 + s * (c1 + s * (c2 + s * c3)) for c0, c1, c2, c3 in piece])

    def acceleration(self, t: float) -> np.ndarray:
        """d^2 r_d/dt^2 [m/s^2] at time t [s] (not used by Eq. 24, which has no feedforward)."""
        piece, s = self._piece(t)
        return np.array([2.0 * c2 + s * (6.0 * c3) for _, _, c2, c3 in piece])

    def errors(self, t: float, r: np.ndarray, rdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r_d - r [m], dr_d/dt - rdot [m/s]) at time t [s] (:meth:`position`'s arithmetic)."""
        piece, s = self._piece(t)
        return (np.array([c0 + s * (c1 + s * (c2 + s * c3)) - p for (c0, c1, c2, c3), p in
                          zip(piece, r.tolist(), strict=True)]),
                np.array([c1 + s * (2.0 * c2 + s * (3.0 * c3)) - p for (_, c1, c2, c3), p in
                          zip(piece, rdot.tolist(), strict=True)]))

    def points(self, count: int = 96) -> np.ndarray:
        """The path at ``count`` times from its first to its last waypoint, and the waypoints
        themselves (count + w, 3) [m] (for reach checks and drawings)."""
        ts = np.linspace(self._t[0], self._t[-1], count)
        return np.vstack([np.array([self.reference(float(t)) for t in ts]),
                          self.coeffs[:, 0]])

    @property
    def center(self) -> np.ndarray:
        """The middle of the waypoints' bounding box (3,) [m] (where a map of the optimal
        brace is read for the path, as at a circle's centre)."""
        pts = self.coeffs[:, 0]
        return 0.5 * (pts.min(axis=0) + pts.max(axis=0))


#: a hand target: the paper's circle (Eq. 26-27) or a path through waypoints
HandTarget = CircleTarget | PathTarget


@dataclass(frozen=True)
class LimitBarrier:
    """Joint-limit avoidance in the null space of the task (beyond the paper; Eq. 24 extended,
    docs/assumptions.md, row 63).

    The posture torque is tau_U = -grad U(theta) of a smooth barrier on the position limits:
    inside a band of width delta_j = ``margin`` x (range of joint j) at each limit, with
    s = (theta_j - (hi_j - delta_j)) / delta_j at the upper and s = ((lo_j + delta_j) -
    theta_j) / delta_j at the lower limit (s > 0 inside the band, s = 1 at the limit),
        U = sum_j K_j delta_j s_+^3 / 3,   tau_U,j = -K_j s_up+^2 + K_j s_lo+^2   [N·m or N],
    zero away from the limits, K_j = ``gain[j]`` at a limit, growing past it; continuously
    differentiable in theta (the closed loop's Jacobian stays continuous). A joint without finite
    limits (continuous) has none.

    :func:`limit_torque` projects it into the null space of the task rows X (the hand's task
    axes, the braced points' position terms and their constraint rows C_q):
        N tau_U = tau_U - X^T (X M^-1 X^T)^+ X M^-1 tau_U,
    the dynamically consistent projector: X M^-1 N tau_U = 0, so the torque changes neither the
    task accelerations nor (through the C_q rows, B N tau_U = 0) the brace force of Eq. 1; added
    to p of Eq. 24 it passes Eq. 23 unchanged ((I - B^+ B) N tau_U = N tau_U, and likewise for
    the inertia-weighted inverse).

    Attributes:
        gain: K_j (n,) [N·m or N] (0: none at that joint).
        lower, upper: the limits (n,) [rad or m] (inf: none).
        margin: delta_j (n,) [rad or m], > 0 where the limits are finite.
    """

    gain: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    margin: np.ndarray

    def torque(self, theta: np.ndarray) -> np.ndarray:
        """tau_U = -grad U (n,) [N·m or N] at the joint angles theta (n,) [rad or m]."""
        out = np.zeros(len(theta))
        for j, (x, k, lo, hi, dlt) in enumerate(zip(theta.tolist(), self.gain.tolist(),
                                                    self.lower.tolist(), self.upper.tolist(),
                                                    self.margin.tolist(), strict=True)):
            if k == 0.0 or not (math.isfinite(lo) and math.isfinite(hi)):
                continue
            up = (x - (hi - dlt)) / dlt
            down = ((lo + dlt) - x) / dlt
            tau = 0.0
            if up > 0.0:
                tau -= k * up * up
            if down > 0.0:
                tau += k * down * down
            out[j] = tau
        return out


#: the relative size below which an eigenvalue of X M^-1 X^T counts as zero (the task rows of
#: an axis the task does not hold, a singular configuration)
NULL_SPACE_RCOND = 1e-10


def null_space_rows(J_hand: np.ndarray, hand_Kp: np.ndarray, braces: Sequence[tuple[
        np.ndarray, np.ndarray, np.ndarray]]) -> np.ndarray:
    """The task rows X (r, n) whose null space the posture torque keeps to: the hand's task
    directions (the rows of K_p4 / max |K_p4| times J_4) and, per braced point, its position
    term's directions (K_p,k / max |K_p,k| times J_k) and its constraint row C_q,k; ``braces``:
    (J_k (3, n), K_p,k (3, 3), C_q,k (n,)) of the control set. Rows of zeros (an axis no task
    holds) are kept: the pseudo-inverse of :func:`limit_torque` ignores them."""
    rows = []
    scale = float(np.abs(hand_Kp).max())
    if scale > 0.0:
        rows.append((hand_Kp / scale).dot(J_hand))
    for J, Kp, Cq in braces:
        scale = float(np.abs(Kp).max())
        if scale > 0.0:
            rows.append((Kp / scale).dot(J))
        rows.append(Cq.reshape(1, -1))
    return np.vstack(rows) if rows else np.zeros((0, J_hand.shape[1]))


def limit_torque(avoid: LimitBarrier, theta: np.ndarray, Minv: np.ndarray,
                 rows: np.ndarray) -> np.ndarray:
    """N tau_U (n,) [N·m or N]: the posture torque of :class:`LimitBarrier` at theta,
    projected into the dynamically consistent null space of the task rows X (r, n) with the
    controller's M^-1 (n, n): tau_U - X^T G^+ X M^-1 tau_U, G = X M^-1 X^T, G^+ its
    pseudo-inverse (eigenvalues below NULL_SPACE_RCOND times the largest count as zero)."""
    tau = avoid.torque(theta)
    if not tau.any() or rows.shape[0] == 0:
        return tau
    XMinv = rows.dot(Minv)                       # (r, n)
    G = XMinv.dot(rows.T)                        # (r, r)
    lam, Q = np.linalg.eigh(G)
    keep = lam > NULL_SPACE_RCOND * max(float(lam[-1]), 0.0)
    inv = np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
    w = Q.T.dot(XMinv.dot(tau))
    return tau - rows.T.dot(Q.dot(inv * w))


class HandTask:
    """The hand term of Eq. 24: J_4^T [K_p4 (r_d4 - r_4) + K_d4 (dr_d4 - dr_4)].

    Args:
        target: the circle (Eq. 26-27) or the path to track.
        Kp, Kd: gain matrices (3, 3) [N/m], [N·s/m] that hold the task-axis selection.
    """

    def __init__(self, target: HandTarget, Kp: np.ndarray, Kd: np.ndarray) -> None:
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
        avoid: joint-limit avoidance in the null space of the task (added to p), or None.
    """

    def __init__(self, hand: HandTask, fn_desired: np.ndarray, brace_Kp: np.ndarray,
                 brace_Kd: np.ndarray, Kv: np.ndarray, weighted: bool = False,
                 saturation: Saturation | None = None, avoid: LimitBarrier | None = None
                 ) -> None:
        self.hand = hand
        self.weighted = bool(weighted)
        self.fn_desired = np.asarray(fn_desired, dtype=float)
        self.brace_Kp = np.asarray(brace_Kp, dtype=float).reshape(-1, 3, 3)
        self.brace_Kd = np.asarray(brace_Kd, dtype=float).reshape(-1, 3, 3)
        self._no_rates = np.zeros((len(self.brace_Kp), 3))
        self.Kv = np.asarray(Kv, dtype=float)
        self.saturation = saturation
        self.avoid = avoid

    def p_term(self, t: float, st: StateTerms, targets: np.ndarray,
               target_rates: np.ndarray | None = None,
               theta: np.ndarray | None = None) -> np.ndarray:
        """p of Eq. 24 [N·m] for brace targets (p, 3) [m] moving at ``target_rates`` [m/s]
        (with ``avoid``, plus the posture torque of :func:`limit_torque` at the joint angles
        theta [rad or m])."""
        b = st.brace
        assert b is not None
        rates = self._no_rates if target_rates is None else target_rates
        p = self.hand.torque(t, st)
        Kp, Kd, r, rdot, J = self.brace_Kp, self.brace_Kd, b.r, b.rdot, b.J
        for k in range(len(targets)):
            force = Kp[k].dot(targets[k] - r[k]) + Kd[k].dot(rates[k] - rdot[k])
            p = p + J[k].T.dot(force)
        if self.avoid is not None:
            assert theta is not None, "the posture term needs the joint angles"
            rows = null_space_rows(st.J_hand, self.hand.Kp,
                                   [(J[k], Kp[k], b.Cq[k]) for k in range(len(targets))])
            p = p + limit_torque(self.avoid, theta, st.Minv, rows)
        return p

    def torque(self, t: float, st: StateTerms, targets: np.ndarray,
               target_rates: np.ndarray | None = None,
               theta: np.ndarray | None = None) -> np.ndarray:
        """tau of Eq. 23 [N·m] (:func:`bracing_torque`), clipped by the saturation if any."""
        rel, b = st.relation, st.brace
        assert rel is not None and b is not None
        p = self.p_term(t, st, targets, target_rates, theta)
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
                 saturation: Saturation | None = None, avoid: LimitBarrier | None = None
                 ) -> None:
        self.hand = hand
        self.Kv = np.asarray(Kv, dtype=float)
        self.gravity_compensation = bool(gravity_compensation)
        self.saturation = saturation
        self.avoid = avoid

    def torque(self, t: float, st: StateTerms, theta: np.ndarray | None = None) -> np.ndarray:
        """tau of Eq. 31 [N·m] (+ g(q), + the posture torque of :func:`limit_torque` in the
        null space of the hand task at the joint angles theta [rad or m] with ``avoid``)."""
        tau = self.hand.torque(t, st)
        if self.avoid is not None:
            assert theta is not None, "the posture term needs the joint angles"
            rows = null_space_rows(st.J_hand, self.hand.Kp, [])
            tau = tau + limit_torque(self.avoid, theta, st.Minv, rows)
        if self.gravity_compensation:
            assert st.g is not None, "evaluate the terms with gravity=True"
            tau = tau + st.g
        return tau if self.saturation is None else self.saturation.torque(tau)

    def voltage(self, t: float, st: StateTerms) -> np.ndarray:
        v = self.Kv * self.torque(t, st)
        return v if self.saturation is None else self.saturation.voltage(v)
