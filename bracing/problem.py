"""The numeric problem of one run: everything an engine needs, as plain arrays in SI units.

A :class:`Problem` is built from a scenario by :class:`bracing.simulation.Simulation` and solved
by an engine: ``bracing.engines.python`` (the readable numpy reference) or
``bracing.engines.native`` (the C++ core on Pinocchio's C++ API). Both engines implement
exactly the equations below and return :class:`Samples`. Nothing in this module computes
physics; it is the contract. The two engines mirror each other file by file (``src/X.cpp`` and
``bracing/X.py`` hold the same equations, the table at the top of docs/native.md), and the C++
``Problem`` (``src/problem.hpp``) keeps the field names below, units included.

Shapes: n joints (velocity dimension nv), nq configuration coordinates, p brace points, N output
samples. Frames are Pinocchio frame ids of ``model``. Vectors are world-frame (z up).

State and coordinates
---------------------
The engines integrate joint *angles* theta in R^n (one per degree of freedom), not Pinocchio's
configuration q in R^nq: a continuous (unbounded revolute) joint has q = (cos theta, sin theta)
at ``joint_q_index[k]``, every other joint q = theta. theta_dot = v in Pinocchio's sense.

Rigid body (Pinocchio, payload 0)
---------------------------------
``model`` carries the motor inertia as armature (so crba gives M + J_m, Eq. 20) and the arm
*without* its payload. The payload is a point mass m at the frame ``payload_fid``; with J_P its
linear world Jacobian (3, n), a_P0 = J_P_dot theta_dot its classical drift and g_w the gravity
vector (``model.gravity.linear``, (0, 0, -9.81) m/s^2):

    M(m)   = M_0 + m J_P^T J_P                                  [kg m^2]
    nle(m) = nle_0 + m J_P^T (a_P0 - g_w)   (nle = h + g)        [N m]
    g(m)   = g_0 - m J_P^T g_w                                  [N m]

(exactly what Pinocchio gives with the point mass added to the model's inertia; an engine may
use either form). The plant's payload m(t) is ``payload_schedule_kg`` interpolated linearly in
``payload_schedule_t_s`` (constant before the first and after the last time; two entries with
the same time make a step). Engines integrate piecewise between the schedule times (the
breakpoints): within a segment (a, b) the payload is the linear function through the one-sided
limits m(a+) and m(b-) (``payload_at(a)``, ``payload_at(b, left=True)``), so an integration stage
at a segment's end never sees the next segment's value.

Brace points (Eq. 2-13), for each point k in the current contact set
-------------------------------------------------------------------
r_k, J_k (3, n) linear LWA Jacobian, a_k0 classical drift; n_k = ``normals[k]`` (any length),
P_k = 1/|n_k|, u_k = n_k P_k:

    C_k = n_k . r_k - d_k,   Cdot_k = n_k . rdot_k,   rdot_k = J_k theta_dot       (Eq. 2)
    Cq_k = n_k^T J_k  (row k of dC/dq^T),  drift_k = n_k . a_k0                      (Eq. 12)
    vt_k = rdot_k - (u_k . rdot_k) u_k,  s_k = vt_k / sqrt(|vt_k|^2 + w^2)           (Eq. 6)
    J_c^T[:, k] = Cq_k^T P_k   (Eq. 5, 7),   J_t^T[:, k] = J_k^T s_k   (Eq. 6, 8)
    drift_total_k = drift_k + 2 alpha Cdot_k + beta^2 C_k      (Baumgarte, alpha, beta in 1/s)

Force relation (Eq. 15-19) with M, bias = nle + D theta_dot (D = ``D`` is D + D_m):

    B = Cq M^-1 (p, n),  M_c = B Cq^T,  A[i, j] = M_c[i, j] P_j - (B J_t^T)[i, j] K_j,
    a = B bias - drift_total                                                        (Eq. 16-19)

Plant (Eq. 20-22): tau_m = K_m i,  f_n = A^-1 (a - B tau_m)  (Eq. 1),
    theta_ddot = M^-1 (tau_m - bias + (J_c^T - J_t^T K) f_n)                         (Eq. 20)
    di/dt = (v - R i - K_m theta_dot) / L                                            (Eq. 21)
with M, nle of the plant payload m(t) and the *contact* set. Without contact, f_n is empty and
theta_ddot = M^-1 (tau_m - bias).

Painlevé: with the contact set non-empty, the run stops ("painleve") when not
(a_min > painleve_ratio * r_min), a_min the smallest real part of the eigenvalues of A (A[0, 0]
for p = 1), r_min the smallest eigenvalue of (M_c P + (M_c P)^T) / 2 (M_c[0, 0] P_0 for p = 1).

Controller
----------
The controller uses its own model: payload m(t) (the plant's, ``estimator`` off) or the estimate
m_hat (``estimator`` on); its M, nle, g, B, a, A are computed like the plant's with that payload,
with the *control* set of brace points (control contains contact; it also holds points that
have just lifted off and are still braced, see lift-off below) and with the friction
coefficients it believes, ``control_friction_K`` (in A of Eq. 19; the plant has ``friction_K``).

Hand target (Eq. 26-27): r_d = c + cos(w t) rho_u + sin(w t) rho_v,
rdot_d = w (cos(w t) rho_v - sin(w t) rho_u); hand r_h, J_h (3, n) at ``hand_fid``.
A path target (``target_t_s`` not empty, w >= 2 waypoints; beyond the paper) replaces the
circle: piece k = the last with t_k <= t (k = 0 before t_0), s = max(t - t_k, 0), and with
(c0, c1, c2, c3) = ``target_coeffs[k]`` (per axis)
    r_d = c0 + s (c1 + s (c2 + s c3)),   rdot_d = c1 + s (2 c2 + s (3 c3))
(a clamped cubic spline at rest at both ends; the last row holds the last waypoint).

    p = J_h^T [Kp_h (r_d - r_h) + Kd_h (rdot_d - J_h theta_dot)]
      + sum_{k in control} J_k^T [Kp_k (b_k - r_k) + Kd_k (bdot_k - rdot_k)]          (Eq. 24)

(Kp_h, Kd_h (3, 3) already hold the task-axis selection; Kp_k, Kd_k (3, 3) the projection onto
the surface plane and the controlled axes; b_k is the brace target, bdot_k its rate, 0 when fixed.)
With ``limit_avoidance`` (beyond the paper) p (and the free law's tau) also holds the posture
torque N tau_U: tau_U,j = -K_j s_up^2 (s_up > 0) + K_j s_lo^2 (s_lo > 0), s_up = (theta_j -
(hi_j - delta_j)) / delta_j, s_lo = ((lo_j + delta_j) - theta_j) / delta_j (K_j =
``limit_gain``, lo, hi = ``limit_lower``, ``limit_upper``, delta = ``limit_margin``; none where a
limit is infinite or K_j = 0), and N tau_U = tau_U - X^T G^+ X M^-1 tau_U, G = X M^-1 X^T, with
the rows X = [Kp_h / max|Kp_h| J_h; per control point Kp_k / max|Kp_k| J_k (if Kp_k != 0) and
Cq_k] (free: the hand's rows only), M^-1 the controller's, G^+ over the eigenvalues above 1e-10
times the largest (a matrix without rows, or tau_U = 0: N tau_U = tau_U).
Braced (control set non-empty), Eq. 23:
    Moore-Penrose:     tau = B^+ (a - A f_nd) + (I - B^+ B) p,  B^+ = B^T (B B^T)^-1
    inertia-weighted:  tau = Cq^T M_c^-1 (a - A f_nd - B p) + p
Free (control set empty), Eq. 31:  tau = J_h^T [Kp_h (r_d - r_h) + Kd_h (rdot_d - rdot_h)]
    (+ g(m_ctrl) with ``free_gravity_compensation``: v = K_v (J_4^T [...] + g(q))).
Actuator limits, only with ``saturate``: tau_j clipped to +-``effort_limit_Nm[j]``, then
v = K_v tau (Eq. 25), then v_j clipped to +-``voltage_limit_V[j]`` (inf means no limit).
A current-controlled drive (``current_loop_gain_V_per_A`` K_i > 0 for any joint): before the
voltage clip, v = K_v tau + K_m theta_dot + K_i (tau / K_m - i_meas) (all joints, elementwise).

Sensor noise: the controller reads the currents i_meas = i + sigma n(t) (sigma =
``current_noise_A``; 0: i_meas = i), n_j(t) the seeded noise of :mod:`bracing.sensors` (a C^2
cubic B-spline through N(0, 1) values at knots ``noise_dt_s`` apart, seed ``noise_seed``,
channel j; identical in both engines): in the current loop above, in the estimator's
tau_m = K_m i_meas, and in the start currents of every seek prediction. The plant's Eq. 20-21
and the energy quadratures use the true i.
Joint position/velocity limits are not part of the engines (checked on the samples afterwards).

Payload estimator (``estimator`` on): a generalized-momentum observer on the payload-0 model.
With p_0 = M_0 theta_dot, the measured motor torque tau_m = K_m i_meas and the measured contact
torque tau_c = (J_c^T - J_t^T K) f_n (the plant's, contact set), the state p_hat (n) obeys
    dp_hat/dt = tau_m + tau_c - D theta_dot + C_0^T theta_dot - g_0 + r,   r = K_O (p_0 - p_hat)
(C_0 the Coriolis matrix of the payload-0 model, K_O = ``observer_gain_per_s``), p_hat(0) = p_0(0),
so r -> -(payload torque). With phi = -J_P^T g_w (the static payload regressor),
    m_raw = -(phi . r) / (phi . phi + 1e-12),   dm_hat/dt = (sclip(m_raw) - m_hat) / tau_m
(tau_m = ``estimate_time_constant_s``, m_max = ``estimate_max_kg``),
m_hat(0) = ``estimate_initial_kg``. sclip is a smooth clip into [0, m_max] with eps =
ESTIMATE_SMOOTHING_KG = 0.01 kg: lo = (x + sqrt(x^2 + eps^2)) / 2, then
sclip = m_max - ((m_max - lo) + sqrt((m_max - lo)^2 + eps^2)) / 2 (a hard clip puts a kink in the
right-hand side at 0 kg, where the estimate sits without payload: 100x the steps of an implicit
method; the smooth one biases the estimate by eps / 2 = 5 g there).

Online brace placement (``online[k]``): the target b_k is a state that follows the map
T_k(m_hat) (``placement_target_m[k]`` interpolated linearly over ``placement_payload_kg``,
clamped at the ends; m_hat = m(t) without estimator):
    u = (T_k(m_hat) - b_k) / tau_b,   bdot_k = u min(1, v_max / |u|)   (0 when u = 0)
(tau_b = ``placement_time_constant_s``, v_max = ``placement_speed_mps``), b_k(0) =
``brace_target_m[k]``. A fixed brace has b_k = ``brace_target_m[k]``, bdot_k = 0.

Seek placement (``seek[k]``; beyond the paper, its Sec. 5): b_k is a state with the same law
towards a goal g_k instead of the map, u = (g_k - b_k) / tau_b; g_k(0) = ``brace_target_m[k]``.
The goals are constants of the right-hand side that change only at the re-plan instants
t_r = r ``seek_replan_s`` (r = 1, 2, ..., t_out[0] < t_r < T), which are breakpoints. At each
t_r the planner of :mod:`bracing.placement` (:class:`~bracing.placement.SeekPlanner`, the C++
``SeekPlanner`` of src/placement) decides, from m_c = m_hat(t_r) (m(t_r) without estimator)
and the contact set:
- due: never while a brace point is out of contact; else the first time; else when
  |m_c - m_plan| > ``seek_replan_payload_kg`` (every radius then restarts at
  ``seek_radius_max_m``); else unless every radius is ``seek_radius_min_m``; else once
  ``seek_refresh_s`` > 0 has passed since the last plan (t_r - t_plan >= refresh - 1e-9).
- one coordinate per plan, in turn: (brace k, direction d = ``seek_directions[k, a]``, the
  non-zero rows of the seek braces in brace order); its radius R; the candidate offsets
  o_i = clip(s + R linspace(-1, 1, ``seek_candidates``), -range, range) - s, with
  s = d . (g_k - ``brace_target_m[k]``) and range = ``seek_range_m``; candidates c_i = g_k + o_i d.
- the cost J_i of a candidate: a *prediction*, the problem of
  :func:`~bracing.placement.prediction_problem` (the controller's model: estimator off, the
  payload schedule the constant m_c, ``friction_K`` = ``control_friction_K``, no noise, no seek,
  ``lift_off_continue`` false, the seek braces online with their goal (brace k: c_i) as a
  one-point map, t_out = (t_r, t_r + settle, t_r + settle + window) with settle =
  ``seek_settle_s``, window = ``seek_window_s``), run by the same engine from the state at t_r
  (theta, theta_dot, i_meas, the targets b; energies 0): J_i = sum_j E_in_j(t_out[2]) -
  E_in_j(t_out[1]) [J], +inf when it stops (any stop reason) or is not finite.
- the step o*: j = the first argmin of J; if J_j is infinite, 0; if j is an end or a neighbour is
  infinite, o_j; else the vertex of the parabola through (o_{j-1}, o_j, o_{j+1}):
  A = (x1 - x0)(f1 - f2), B = (x1 - x2)(f1 - f0), den = A - B, vertex = x1 - ((x1 - x0) A -
  (x1 - x2) B) / (2 den), clipped to [x0, x2] (x1 itself unless den < 0).
- g_k += o* d; R := min(max(2 |o*|, R / 4, R_min), R_max); m_plan = m_c, t_plan = t_r; the next
  coordinate. Each plan is recorded (``Samples.plans``).

Energy quadratures (Eq. 29-30 and the power balance): d/dt of
E_in_j = v_j i_j (n), then losses: R i^2 (sum), D theta_dot^2 (sum, D = D + D_m), the friction loss
sum_k K_k f_n,k (s_k . rdot_k), and the normal-force work sum_k f_n,k P_k Cdot_k (contact set).

Initial state: theta(0) = ``theta0``, theta_dot(0) = 0, p_hat(0) = 0, m_hat(0) =
``estimate_initial_kg``, b_k(0) = ``brace_target_m[k]``, the quadratures 0, and the currents
i_j(0) = tau_j(0) / K_m,j where ``current_from_command[j]``, else 0, with tau(0) the controller's
torque command (after the torque clip) at t = 0 and that state, with the initial sets (the
command does not depend on i).

Contact events (unilateral contact)
-----------------------------------
Initially contact = control = all points (braced) or empty (free). After every accepted step:
- a point in contact whose f_n < 0 lifts off (event ``lift_off``); with ``lift_off_continue``
  false the run stops there ("lift_off"); else it leaves the contact set but stays in control;
- a point in control but not in contact whose gap C/|n| exceeds ``lift_off_gap_m`` is released
  (``released``): it leaves control (the free law for it);
- a lifted point is *armed* once its gap exceeds TOUCH_GAP_M = 1e-9 m; an armed lifted point
  touches down (``touch_down``) when its gap falls below 0 (unarmed: below -TOUCH_GAP_M); it joins
  contact and control, with a plastic impact
      theta_dot+ = theta_dot - M^-1 Cq^T (Cq M^-1 Cq^T)^-1 min(Cq theta_dot, 0)
  over the new contact set (plant M); with the estimator, p_hat jumps by M_0 (theta_dot+ -
  theta_dot-) too (the contact impulse is part of the measured contact torque).
Event times are located inside the step to 1e-9 s (the event function is min over f_n of the
contact points [N], touch-down functions [m], release functions [m]); the state at the event
comes from integrating the step's start to the event time, and the rest of the step is
integrated again after the switch (output samples in it are recorded again).

Stops: ``painleve``, ``lift_off``, ``diverged`` (non-finite state or brace terms, singular
matrix, a step below 1e-10 s, or more than MAX_STEPS_PER_S = 20000 accepted and rejected steps per
simulated second, at least 1000: a bound on the work of a run whose inputs make it absurdly
stiff). The samples end at the last output time reached.

Messages (identical in both engines):
- painleve: ``Painlevé: A of Eq. 19 fell to {a_min:.3g} (M_c P = {r_min:.3g}); friction would
  make the brace force grow without bound``
- lift_off: ``lift-off: brace [k, ...] force went below 0 N at t = {t:.6f} s``
- diverged: ``diverged: <what>``
followed by `` (stopped at t = {t_last_sample:.2f} s)``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

#: touch-down hysteresis [m] (see the module docstring)
TOUCH_GAP_M = 1e-9
#: smallest integration step [s] before a run is declared diverged
MIN_STEP_S = 1e-10
#: event location tolerance [s]
EVENT_TOL_S = 1e-9
#: width [kg] of the payload estimate's smooth clip into [0, m_max]
ESTIMATE_SMOOTHING_KG = 0.01
#: the most integration steps (accepted + rejected) per simulated second, at least 1000 in all
MAX_STEPS_PER_S = 20_000


def smooth_clip(x: float, upper: float, eps: float = ESTIMATE_SMOOTHING_KG) -> float:
    """The smooth clip of x into [0, upper] of the payload estimator (see the module docstring)."""
    lo = 0.5 * (x + (x * x + eps * eps) ** 0.5)
    gap = upper - lo
    return upper - 0.5 * (gap + (gap * gap + eps * eps) ** 0.5)


def step_budget(duration_s: float) -> int:
    """The largest number of steps (accepted + rejected) a run of ``duration_s`` [s] may take."""
    return max(1000, int(MAX_STEPS_PER_S * duration_s))


@dataclass(frozen=True, eq=False)
class Problem:
    """One run, as arrays (see the module docstring for every equation).

    Attributes:
        model: Pinocchio model of the arm without payload, armature = J_m [kg m^2].
        n: joints (velocity dimension) [-].
        joint_q_index: (n,) index of each degree of freedom's first coordinate in Pinocchio's q.
        joint_unbounded: (n,) True for a continuous joint (q = cos theta, sin theta).
        hand_fid: hand frame id (the task point r_4 of Eq. 24).
        brace_fids: (p,) brace point frame ids (r_i of Eq. 3).
        payload_fid: frame id of the payload point mass.
        payload_schedule_t_s, payload_schedule_kg: (k,) the plant payload m(t) [s], [kg], k >= 1.
        D: (n,) joint + reducer viscous friction D + D_m [N m s/rad].
        Km: (n,) torque constant at the joint [N m/A] (= back-EMF constant [V s/rad]).
        R: (n,) resistance [ohm].  L: (n,) inductance [H].  Kv: (n,) torque-to-voltage [V/(N m)].
        normals: (p, 3) surface normals n_k [-].  offsets: (p,) d_k [m].
        friction_K: (p,) sliding friction K_k [-] (Eq. 13).
        control_friction_K: (p,) the K_k the controller believes (its Eq. 19) [-].
        slip_width_mps: w [m/s] of the regularised sliding direction (Eq. 6).
        baumgarte_alpha, baumgarte_beta: constraint stabilisation [1/s].
        painleve_ratio: stop threshold (see Painlevé) [-].
        circle_center_m, circle_u_m, circle_v_m: (3,) c, rho u, rho v of Eq. 26-27 [m].
        circle_omega: w [rad/s] (the circle's fields are unused with a path target).
        target_t_s: (w,) the path target's waypoint times [s] (w = 0: the circle).
        target_coeffs: (w, 4, 3) its spline pieces (c0 [m], c1 [m/s], c2 [m/s^2], c3 [m/s^3]).
        hand_Kp, hand_Kd: (3, 3) K_p4 [N/m], K_d4 [N s/m] with the task-axis selection.
        brace_Kp, brace_Kd: (p, 3, 3) brace position gains with projections [N/m], [N s/m].
        brace_target_m: (p, 3) fixed brace targets b_k (initial b_k when online) [m].
        fn_desired_N: (p,) f_nd [N] (Eq. 28).
        weighted_inverse: use C_q^T M_c^-1 instead of B^+ in Eq. 23.
        braced: the run starts with every brace point in contact (else the free arm).
        free_gravity_compensation: the free law adds g(q) (Eq. 31 + gravity).
        saturate: clip tau at ``effort_limit_Nm`` and v at ``voltage_limit_V``.
        current_loop_gain_V_per_A: (n,) K_i of a current-controlled drive [V/A]; all 0: Eq. 25.
        effort_limit_Nm, voltage_limit_V: (n,) limits [N m], [V] (inf: none).
        limit_avoidance: add the null-space posture torque of the joint limits.
        limit_gain: (n,) K_j [N m or N].  limit_lower, limit_upper: (n,) [rad or m] (inf: none).
        limit_margin: (n,) delta_j [rad or m] (> 0 where both limits are finite and K_j > 0).
        lift_off_continue: a lift-off does not stop the run.
        lift_off_gap_m: release height of a lifted brace point [m].
        estimator: the controller estimates the payload (else it knows m(t)).
        observer_gain_per_s: K_O [1/s].  estimate_time_constant_s: tau_m [s].
        estimate_initial_kg: m_hat(0) [kg].  estimate_max_kg: clip of m_raw [kg].
        current_noise_A: sigma of the current sensors [A] (0: none).
        noise_seed: seed of the sensor noise.  noise_dt_s: its knot spacing [s].
        online: (p,) brace targets that follow the map.
        placement_payload_kg: (m,) increasing payload grid of the map [kg].
        placement_target_m: (p, m, 3) brace target per payload [m] (rows of fixed braces unused).
        placement_time_constant_s: tau_b [s].  placement_speed_mps: v_max [m/s].
        seek: (p,) brace targets the seek planner moves (see "Seek placement").
        seek_directions: (p, 2, 3) unit search directions in each brace's surface [-] (zero rows
            unused).
        seek_replan_s: re-plan period [s].  seek_settle_s, seek_window_s: a prediction's settle
            and scored window [s].  seek_radius_max_m, seek_radius_min_m: R_max, R_min [m].
        seek_candidates: predictions per plan (odd, >= 3).  seek_replan_payload_kg: the estimate
            change that restarts a search [kg].  seek_refresh_s: a converged seek plans again
            after this long (0: never) [s].  seek_range_m: the largest |d . (g_k - target)| [m].
        rtol, atol: integration tolerances.  max_step_s: largest step [s].
        t_out: (N,) output times [s]; t_out[0] = 0 for a run (a seek prediction starts at its
            re-plan time, from a given state).
        theta0: (n,) initial joint angles [rad] (theta_dot(0) = 0).
        current_from_command: (n,) i_j(0) = tau_j(0) / K_m,j [A] (the controller's command at
            the initial state, which does not depend on i) where True, else i_j(0) = 0.
    """

    model: pin.Model
    n: int
    joint_q_index: np.ndarray
    joint_unbounded: np.ndarray
    hand_fid: int
    brace_fids: np.ndarray
    payload_fid: int
    payload_schedule_t_s: np.ndarray
    payload_schedule_kg: np.ndarray
    D: np.ndarray
    Km: np.ndarray
    R: np.ndarray
    L: np.ndarray
    Kv: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    friction_K: np.ndarray
    control_friction_K: np.ndarray
    slip_width_mps: float
    baumgarte_alpha: float
    baumgarte_beta: float
    painleve_ratio: float
    circle_center_m: np.ndarray
    circle_u_m: np.ndarray
    circle_v_m: np.ndarray
    circle_omega: float
    target_t_s: np.ndarray
    target_coeffs: np.ndarray
    hand_Kp: np.ndarray
    hand_Kd: np.ndarray
    brace_Kp: np.ndarray
    brace_Kd: np.ndarray
    brace_target_m: np.ndarray
    fn_desired_N: np.ndarray
    weighted_inverse: bool
    braced: bool
    free_gravity_compensation: bool
    saturate: bool
    current_loop_gain_V_per_A: np.ndarray
    effort_limit_Nm: np.ndarray
    voltage_limit_V: np.ndarray
    limit_avoidance: bool
    limit_gain: np.ndarray
    limit_lower: np.ndarray
    limit_upper: np.ndarray
    limit_margin: np.ndarray
    lift_off_continue: bool
    lift_off_gap_m: float
    estimator: bool
    observer_gain_per_s: float
    estimate_time_constant_s: float
    estimate_initial_kg: float
    estimate_max_kg: float
    current_noise_A: float
    noise_seed: int
    noise_dt_s: float
    online: np.ndarray
    placement_payload_kg: np.ndarray
    placement_target_m: np.ndarray
    placement_time_constant_s: float
    placement_speed_mps: float
    seek: np.ndarray
    seek_directions: np.ndarray
    seek_replan_s: float
    seek_settle_s: float
    seek_window_s: float
    seek_radius_max_m: float
    seek_radius_min_m: float
    seek_candidates: int
    seek_replan_payload_kg: float
    seek_refresh_s: float
    seek_range_m: float
    rtol: float
    atol: float
    max_step_s: float
    t_out: np.ndarray
    theta0: np.ndarray
    current_from_command: np.ndarray

    @property
    def p(self) -> int:
        """Brace points p [-]."""
        return len(self.brace_fids)

    @property
    def nq(self) -> int:
        """Pinocchio configuration size [-]."""
        return int(self.model.nq)

    def q_of(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio's q (nq,) for joint angles theta (n,) [rad]."""
        from bracing.model import configuration

        return configuration(self.model, theta)

    def payload_at(self, t: float, left: bool = False) -> float:
        """The plant's payload m(t) [kg] (linear in the schedule, constant outside it); at a
        step the value after it, or with ``left`` the value before it (the limit from the left).
        """
        ts, ms = self.payload_schedule_t_s, self.payload_schedule_kg
        if t < ts[0] or (left and t == ts[0]):
            return float(ms[0])
        if t > ts[-1] or (not left and t == ts[-1]):
            return float(ms[-1])
        k = int(np.searchsorted(ts, t, side="left" if left else "right"))   # ts[k-1] <= t < ts[k]
        t0, t1 = float(ts[k - 1]), float(ts[k])
        if t1 == t0:
            return float(ms[k])
        return float(ms[k - 1] + (ms[k] - ms[k - 1]) * (t - t0) / (t1 - t0))

    def replan_times(self) -> np.ndarray:
        """The seek's re-plan instants r ``seek_replan_s`` in (t_out[0], T) [s] (none without a
        seek brace)."""
        t0, T = float(self.t_out[0]), float(self.t_out[-1])
        if not np.any(self.seek):
            return np.zeros(0)
        dt = float(self.seek_replan_s)
        first, last = math.floor(t0 / dt) + 1, math.ceil(T / dt) - 1
        times = np.array([r * dt for r in range(first, last + 1)])
        return times[(times > t0) & (times < T)]

    def breakpoints(self) -> np.ndarray:
        """Times in (t_out[0], T) where m(t) has a kink or a step, and the seek's re-plan
        instants: a new integration segment starts at each."""
        t0, T = float(self.t_out[0]), float(self.t_out[-1])
        ts = np.unique(np.concatenate([self.payload_schedule_t_s, self.replan_times()]))
        return ts[(ts > t0) & (ts < T)]

    def segments(self) -> list[tuple[float, float, float, float]]:
        """The integration segments (a, b, m(a+), m(b-)) [s, s, kg, kg] from t_out[0] to T."""
        edges = [float(self.t_out[0]), *self.breakpoints().tolist(), float(self.t_out[-1])]
        return [(a, b, self.payload_at(a), self.payload_at(b, left=True))
                for a, b in itertools.pairwise(edges)]

    def to_native(self) -> dict[str, Any]:
        """The problem as the C++ core reads it: the model serialised (Pinocchio's text
        archive, ``saveToString``), every other field as a float64/int64/bool array or scalar."""
        out: dict[str, Any] = {}
        for f in self.__dataclass_fields__:
            value = getattr(self, f)
            if f == "model":
                out["model"] = value.saveToString()
            elif isinstance(value, np.ndarray):
                dtype = {"b": np.bool_, "i": np.int64, "u": np.int64}.get(value.dtype.kind,
                                                                           np.float64)
                out[f] = np.ascontiguousarray(value, dtype=dtype)
            else:
                out[f] = value
        return out


@dataclass
class Samples:
    """What an engine returns: the output samples up to the last time reached, and the run's
    events, stop and counters. Arrays over the N samples reached.

    Attributes:
        t: (N,) [s].  theta, dtheta: (N, n) [rad], [rad/s].  i: (N, n) [A].  v: (N, n) [V].
        fn: (N, p) brace forces [N] (0 while lifted); (N, 0) for a free run.
        hand, hand_d: (N, 3) hand position and target [m].
        brace: (N, p, 3) brace point positions [m].
        constraint: (N, p) C/|n| [m] of the points in contact, NaN for the others.
        energy_in: (N, n) running int v_j i_j dt [J].
        losses: (N, 4) running R i^2, viscous, friction loss and normal-force work [J].
        payload_kg: (N,) the plant's payload m(t) [kg].
        payload_est_kg: (N,) the estimate m_hat [kg] (NaN without estimator).
        brace_target: (N, p, 3) brace targets b_k [m].
        events: contact events ({"t_s", "type", "brace"}).
        plans: the seek's plans, in time order ({"t_s", "brace", "direction", "payload_kg",
            "offsets_m", "costs_J", "step_m", "goal_m", "radius_m"}, see "Seek placement").
        stop_reason: None, "painleve", "lift_off" or "diverged".
        stop_message: the message of the module docstring (with the stop time).
        steps, rejected, evaluations, jacobians: integrator counters.
        engine: "python" or "native".
        wall_time_s: seconds spent in the engine.
    """

    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    i: np.ndarray
    v: np.ndarray
    fn: np.ndarray
    hand: np.ndarray
    hand_d: np.ndarray
    brace: np.ndarray
    constraint: np.ndarray
    energy_in: np.ndarray
    losses: np.ndarray
    payload_kg: np.ndarray
    payload_est_kg: np.ndarray
    brace_target: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    plans: list[dict[str, Any]] = field(default_factory=list)
    stop_reason: str | None = None
    stop_message: str = ""
    steps: int = 0
    rejected: int = 0
    evaluations: int = 0
    jacobians: int = 0
    engine: str = ""
    wall_time_s: float = 0.0


@dataclass
class IntegratorStats:
    """Counters of one integration: accepted and rejected steps, right-hand-side evaluations,
    Jacobian evaluations (0 for an explicit method), as :class:`Samples` carries them."""

    steps: int = 0
    rejected: int = 0
    evaluations: int = 0
    jacobians: int = 0


#: an engine: ``run(problem, progress) -> Samples``; progress(t [s]) may be called as it goes
Engine = Callable[[Problem, Callable[[float], None] | None], Samples]
