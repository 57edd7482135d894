"""Compiled arithmetic of the paper's equations (numba), one function per group of equations.

Pinocchio supplies M + J_m, its inverse, h + g, frame positions, Jacobians and classical drifts;
everything computed from them lives here, once, and is used both by the readable classes
(:mod:`bracing.constraint`, :mod:`bracing.dynamics`, :mod:`bracing.control`) and by the fused
right-hand side of the simulator. Shapes: n joints, p brace points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: compile once, cache on disk, release the GIL (sweeps and tests run many processes)
_jit = njit(cache=True, fastmath=False, nogil=True)


@_jit
def brace_kinematics(normals, unit_normals, offsets, width2, r, Js, drift_vec, dq):
    """Eq. 2-12 for p brace points on planes n_i · r = d_i.

    Args:
        normals: n_i (p, 3); unit_normals: n_i / |n_i| (p, 3); offsets: d_i (p,) [m].
        width2: squared regularisation width w^2 [m^2/s^2] of the sliding direction (Eq. 6).
        r: positions (p, 3) [m]; Js: linear Jacobians (p, 3, n) [m/rad];
        drift_vec: classical accelerations at ddq = 0 (p, 3) [m/s^2]; dq: (n,) [rad/s].

    Returns:
        rdot (p, 3) [m/s], C (p,) (Eq. 2), Cdot (p,), Cq = dC/dq^T (p, n),
        Jt_T (n, p) (Eq. 6, 8), drift (p,) (Eq. 12), slip speed (p,) [m/s], slip_dir (p, 3).
    """
    p, n = Js.shape[0], Js.shape[2]
    rdot = np.zeros((p, 3))
    C = np.zeros(p)
    Cdot = np.zeros(p)
    Cq = np.zeros((p, n))
    Jt_T = np.zeros((n, p))
    drift = np.zeros(p)
    slip = np.zeros(p)
    slip_dir = np.zeros((p, 3))
    for k in range(p):
        for a in range(3):
            s = 0.0
            for j in range(n):
                s += Js[k, a, j] * dq[j]
            rdot[k, a] = s
        un = 0.0
        for a in range(3):
            C[k] += normals[k, a] * r[k, a]
            Cdot[k] += normals[k, a] * rdot[k, a]
            drift[k] += normals[k, a] * drift_vec[k, a]
            un += unit_normals[k, a] * rdot[k, a]
        C[k] -= offsets[k]
        vt = np.empty(3)
        s2 = 0.0
        for a in range(3):
            vt[a] = rdot[k, a] - un * unit_normals[k, a]
            s2 += vt[a] * vt[a]
        slip[k] = math.sqrt(s2)
        den = math.sqrt(s2 + width2)
        for a in range(3):
            slip_dir[k, a] = vt[a] / den
        for j in range(n):
            cq = 0.0
            jt = 0.0
            for a in range(3):
                cq += normals[k, a] * Js[k, a, j]
                jt += slip_dir[k, a] * Js[k, a, j]
            Cq[k, j] = cq
            Jt_T[j, k] = jt
    return rdot, C, Cdot, Cq, Jt_T, drift, slip, slip_dir


@_jit
def force_relation(Cq, Minv, Jt_T, K, P, bias, drift_total):
    """Eq. 15-19: B = Cq M^-1, M_c = B Cq^T, A = M_c P - B J_t^T K, a = B bias - drift.

    Args:
        Cq: (p, n); Minv: (n, n); Jt_T: (n, p); K, P: (p,); bias: D dq + h + g (n,) [N·m];
        drift_total: drift of Eq. 12 plus stabilisation (p,) [m/s^2].

    Returns:
        B (p, n), a (p,), A (p, p), Mc (p, p).
    """
    B = Cq @ Minv
    Mc = B @ Cq.T
    BJt = B @ Jt_T
    p = Cq.shape[0]
    A = np.empty((p, p))
    for i in range(p):
        for j in range(p):
            A[i, j] = Mc[i, j] * P[j] - BJt[i, j] * K[j]
    a = B @ bias - drift_total
    return B, a, A, Mc


@_jit
def solve_force(A, a, B, tau):
    """f_n [N] from Eq. 1: A f_n = a - B tau."""
    rhs = a - B @ tau
    if A.shape[0] == 1:
        return rhs / A[0, 0]
    return np.linalg.solve(A, rhs)


@_jit
def painleve_margin(A, Mc, P):
    """(smallest eigenvalue real part of A, smallest eigenvalue of M_c P): A -> 0 is Painlevé."""
    if A.shape[0] == 1:
        return A[0, 0], Mc[0, 0] * P[0]
    ref = Mc * P.reshape(1, -1)
    sym = 0.5 * (ref + ref.T)
    return np.min(np.linalg.eigvals(A.astype(np.complex128)).real), np.min(np.linalg.eigvalsh(sym))


@_jit
def constrained_acceleration(Minv, tau, bias, Jc_T, Jt_T, K, fn):
    """Eq. 20: ddq = (M + J_m)^-1 (tau - bias + (J_c^T - J_t^T K) f_n) [rad/s^2]."""
    g = tau - bias
    n, p = Jc_T.shape
    for j in range(n):
        for k in range(p):
            g[j] += (Jc_T[j, k] - Jt_T[j, k] * K[k]) * fn[k]
    return Minv @ g


@_jit
def hand_torque(kp, kd, rd, drd, hand, hand_vel, J_hand):
    """J_4^T [K_p4 (r_d - r) + K_d4 (dr_d - dr)] of Eq. 24 and 31 [N·m]; kp, kd (3,) per axis."""
    f = kp * (rd - hand) + kd * (drd - hand_vel)
    n = J_hand.shape[1]
    out = np.zeros(n)
    for j in range(n):
        for a in range(3):
            out[j] += J_hand[a, j] * f[a]
    return out


@_jit
def brace_torque(kp_proj, kd_proj, targets, r, rdot, Js):
    """Brace term of Eq. 24: sum_i J_i^T [K_p P_i (r_di - r_i) - K_d P_i dr_i] [N·m]."""
    p, n = Js.shape[0], Js.shape[2]
    out = np.zeros(n)
    for k in range(p):
        f = kp_proj[k] @ (targets[k] - r[k]) - kd_proj[k] @ rdot[k]
        for j in range(n):
            for a in range(3):
                out[j] += Js[k, a, j] * f[a]
    return out


@_jit
def bracing_torque(B, a, A, fn_desired, p_vec):
    """Eq. 23: tau = B^+ (a - A f_nd) + (I - B^+ B) p, B^+ = B^T (B B^T)^-1 [N·m]."""
    BBt = B @ B.T
    Bt = np.ascontiguousarray(B.T)
    Bp = Bt / BBt[0, 0] if BBt.shape[0] == 1 else Bt @ np.linalg.inv(BBt)
    return Bp @ (a - A @ fn_desired) + p_vec - Bp @ (B @ p_vec)


@_jit
def bracing_torque_weighted(B, Cq, Mc, a, A, fn_desired, p_vec):
    """Eq. 23 with the inertia-weighted inverse B^# = M B^T (B M B^T)^-1 = C_q^T M_c^-1 [N·m].

    Since B = C_q M^-1, B^# needs no M: tau = C_q^T M_c^-1 (a - A f_nd - B p) + p. It satisfies
    B tau = a - A f_nd like Eq. 23, and its null space I - B^# B is the dynamically consistent
    one: the force term loads the joints in proportion to how they move the brace points
    (C_q^T), not to how light they are (B^T = M^-1 C_q^T).
    """
    rhs = a - A @ fn_desired - B @ p_vec
    lam = rhs / Mc[0, 0] if Mc.shape[0] == 1 else np.linalg.solve(Mc, rhs)
    return Cq.T @ lam + p_vec


@_jit
def circle_target(center, ru, rv, omega, t):
    """Eq. 26-27: r_d = c + cos(w t) rho u + sin(w t) rho v and its rate [m, m/s]."""
    c, s = math.cos(omega * t), math.sin(omega * t)
    rd = center + c * ru + s * rv
    drd = (omega * c) * rv - (omega * s) * ru
    return rd, drd


@_jit
def braced_rates(out, Minv, nle, dq, i, Dtot, Km, R, invL, Kv, kp_h, kd_h, target, t, hand,
                 J_hand, normals, unit_normals, offsets, P, K, width2, alpha, beta2, r, Js,
                 drift_vec, kp_proj, kd_proj, targets, fn_desired, weighted):
    """The whole right-hand side of a braced arm under the bracing controller (Eq. 1-25).

    ``target`` (4, 3) holds the circle of Eq. 26-27: centre, rho u, rho v, (omega, 0, 0).
    ``weighted`` selects the inertia-weighted inverse of :func:`bracing_torque_weighted`
    instead of the paper's Moore-Penrose B^+.
    Fills ``out`` with (dq, ddq, di/dt, v_j i_j, R i^2, (D + D_m) dq^2, friction loss,
    normal-force work) and returns (f_n, v, min eig A, min eig M_c P).
    """
    n = dq.shape[0]
    rd, drd = circle_target(target[0], target[1], target[2], target[3, 0], t)   # Eq. 26-27
    rdot, C, Cdot, Cq, Jt_T, drift, _, slip_dir = brace_kinematics(
        normals, unit_normals, offsets, width2, r, Js, drift_vec, dq)
    bias = nle + Dtot * dq
    drift_total = drift + 2.0 * alpha * Cdot + beta2 * C          # Eq. 12 + Baumgarte
    B, a, A, Mc = force_relation(Cq, Minv, Jt_T, K, P, bias, drift_total)
    p_vec = hand_torque(kp_h, kd_h, rd, drd, hand, J_hand @ dq, J_hand) + brace_torque(
        kp_proj, kd_proj, targets, r, rdot, Js)                     # Eq. 24
    if weighted:
        v = Kv * bracing_torque_weighted(B, Cq, Mc, a, A, fn_desired, p_vec)
    else:
        v = Kv * bracing_torque(B, a, A, fn_desired, p_vec)         # Eq. 23, 25
    tau = Km * i                                                    # Eq. 20
    fn = solve_force(A, a, B, tau)                                  # Eq. 1
    Jc_T = Cq.T * P.reshape(1, -1)                                  # Eq. 5, 7
    ddq = constrained_acceleration(Minv, tau, bias, Jc_T, Jt_T, K, fn)
    di = (v - R * i - Km * dq) * invL                               # Eq. 21
    out[:n] = dq
    out[n:2 * n] = ddq
    out[2 * n:3 * n] = di
    out[3 * n:4 * n] = v * i
    out[4 * n] = np.sum(R * i * i)
    out[4 * n + 1] = np.sum(Dtot * dq * dq)
    fric = 0.0
    work = 0.0
    for k in range(fn.shape[0]):
        sv = 0.0
        for c in range(3):
            sv += slip_dir[k, c] * rdot[k, c]
        fric += K[k] * fn[k] * sv
        work += fn[k] * P[k] * Cdot[k]
    out[4 * n + 2] = fric
    out[4 * n + 3] = work
    a_min, r_min = painleve_margin(A, Mc, P)
    return fn, v, a_min, r_min


@_jit
def free_rates(out, Minv, nle, dq, i, Dtot, Km, R, invL, Kv, kp_h, kd_h, target, t, hand,
               J_hand):
    """Right-hand side of the free arm under the Jacobian-transpose controller (Eq. 31).

    Fills ``out`` like :func:`braced_rates` (friction and normal work 0) and returns v.
    """
    n = dq.shape[0]
    rd, drd = circle_target(target[0], target[1], target[2], target[3, 0], t)   # Eq. 26-27
    v = Kv * hand_torque(kp_h, kd_h, rd, drd, hand, J_hand @ dq, J_hand)   # Eq. 31
    tau = Km * i
    bias = nle + Dtot * dq
    ddq = Minv @ (tau - bias)
    out[:n] = dq
    out[n:2 * n] = ddq
    out[2 * n:3 * n] = (v - R * i - Km * dq) * invL
    out[3 * n:4 * n] = v * i
    out[4 * n] = np.sum(R * i * i)
    out[4 * n + 1] = np.sum(Dtot * dq * dq)
    out[4 * n + 2] = 0.0
    out[4 * n + 3] = 0.0
    return v


@_jit
def rk_stage(y, h, a_row, K, s, out):
    """out = y + h sum_{j<s} a_row[j] K[j] (a Runge-Kutta stage point)."""
    for c in range(y.shape[0]):
        acc = 0.0
        for j in range(s):
            acc += a_row[j] * K[j, c]
        out[c] = y[c] + h * acc


@_jit
def rk_error(y, y_new, h, e_row, K, rtol, atol):
    """RMS of the embedded error estimate h sum_j e_j K_j over atol + rtol max(|y|, |y_new|)."""
    tot = 0.0
    m = y.shape[0]
    for c in range(m):
        acc = 0.0
        for j in range(K.shape[0]):
            acc += e_row[j] * K[j, c]
        sc = atol[c] + rtol * max(abs(y[c]), abs(y_new[c]))
        x = h * acc / sc
        tot += x * x
    return math.sqrt(tot / m)
