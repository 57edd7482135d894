"""The Python engine: the readable reference implementation of :mod:`bracing.problem`.

Numpy and Pinocchio's Python bindings only, composed from the classes of the paper's equations
(:mod:`bracing.constraint` Eq. 2-19, :mod:`bracing.dynamics` Eq. 20-22, :mod:`bracing.control`
Eq. 23-31, :mod:`bracing.estimator`, :mod:`bracing.placement`) and integrated by our own
Dormand-Prince 5(4) (:mod:`bracing.integrate`) with the contact events of :mod:`bracing.events`.
It shares no arithmetic with the C++ core: it is the reference of the tests and the fallback
where no compiler was found. The payload enters as inertia of the Pinocchio model (the C++ core
may add it as a point mass; the two agree, see the module docstring of :mod:`bracing.problem`).

State y = (theta (n), theta_dot (n), i (n), [p_hat (n), m_hat (1)] with the estimator,
[b_k (3) per online brace], E_in (n), losses (4)).

Speed: a pair of contact/control sets with at most one brace point each (every run with one
brace point, the free arm, a lifted point still braced) is evaluated by :class:`_PointLoop`, the
classes' arithmetic written out in one function with the point's scalars as Python floats: the
same operations in the same order, so the same numbers bit for bit (the adaptive step sequence
follows the last bits of the rates), at a third of the cost. ``ClosedLoop(problem, fused=False)``
evaluates every set with the classes; tests/test_python_engine.py compares the two.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from bracing.constraint import BraceConstraint, PlaneSurface
from bracing.control import BracingController, CircleTarget, FreeController, HandTask, Saturation
from bracing.dynamics import NO_FORCE, CoupledDynamics, PainleveStop, StateTerms
from bracing.estimator import ObserverGains, PayloadObserver
from bracing.events import ContactEvents, LiftOffStop
from bracing.integrate import IntegratorStats, StepCollapse
from bracing.model import LWA
from bracing.motor import DriveParameters, VoltageLaw
from bracing.placement import PlacementMap, target_rate
from bracing.problem import Problem, Samples

Points = tuple[int, ...]


class _PayloadArm:
    """A copy of the problem's model whose payload point mass can be set (4 µs, no reparse)."""

    def __init__(self, problem: Problem) -> None:
        self.model = problem.model.copy()
        self.hand_fid = int(problem.hand_fid)
        frame = self.model.frames[int(problem.payload_fid)]
        self._joint = int(frame.parentJoint)
        self._placement = frame.placement.copy()
        self._base = self.model.inertias[self._joint].copy()
        self.payload_kg = 0.0

    def set_payload(self, mass_kg: float) -> None:
        if mass_kg != self.payload_kg:
            point = pin.Inertia(float(mass_kg), np.zeros(3), np.zeros((3, 3)))
            self.model.inertias[self._joint] = self._base + self._placement.act(point)
            self.payload_kg = float(mass_kg)


class Layout:
    """Where each part of the state y lives (see the module docstring)."""

    def __init__(self, problem: Problem) -> None:
        n = problem.n
        self.n = n
        self.theta, self.dtheta, self.i = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
        k = 3 * n
        self.p_hat = slice(k, k + n) if problem.estimator else slice(k, k)
        k = self.p_hat.stop
        self.m_hat = k if problem.estimator else -1
        k += 1 if problem.estimator else 0
        self.online = [int(j) for j in np.flatnonzero(problem.online)]
        self.b = {j: slice(k + 3 * c, k + 3 * c + 3) for c, j in enumerate(self.online)}
        k += 3 * len(self.online)
        self.energy = slice(k, k + n)
        self.losses = slice(k + n, k + n + 4)
        self.size = k + n + 4


class _SetPlan(NamedTuple):
    """What one pair of contact and control sets needs at every evaluation (built once).

    Attributes:
        plant: Eq. 20-22 on the plant with the points in contact.
        ctrl: the controller's model terms with the points it braces, or None when they are
            the plant's (no estimator and control = contact).
        controller: Eq. 23-25 for the braced points, or None (the free law, Eq. 31).
        control_idx: the braced points (indices into the problem's brace points).
        targets: their fixed targets b_k (len(control), 3) [m], or None when one is online.
        plant_gravity, ctrl_gravity: evaluate g(q) in the plant's / the controller's terms.
        point: with at most one point in each set, the closed loop as one function (the
            same arithmetic), else None.
    """

    plant: CoupledDynamics
    ctrl: CoupledDynamics | None
    controller: BracingController | None
    control_idx: list[int]
    targets: np.ndarray | None
    plant_gravity: bool
    ctrl_gravity: bool
    point: _PointLoop | None


class _PointModel:
    """:meth:`CoupledDynamics.terms` (Eq. 2-19) of one dynamics with at most one brace point, in
    one function: the same operations in the same order (so the same numbers, bit for bit), the
    point's scalars as Python floats and its (3,) vectors as three floats where that saves a
    numpy call (an operation on floats is the IEEE operation numpy applies element by element;
    numpy's sums of three products are left to right)."""

    def __init__(self, dyn: CoupledDynamics) -> None:
        self.dyn, self.model, self.data = dyn, dyn.model, dyn.data
        self.hand_fid = int(dyn.robot.hand_fid)
        self.D = dyn.drive.D_total
        cons = dyn.constraint
        self.braced = cons is not None
        if cons is not None:
            self.fid = int(cons.frame_ids[0])
            self.normal = cons.normals[0].copy()
            self.n_xyz = tuple(cons.normals[0].tolist())
            self.u_xyz = tuple(cons.unit_normals[0].tolist())
            self.d, self.P, self.K = (float(cons.offsets[0]), float(cons.P[0]),
                                      float(cons.K[0]))
            self.w2, self.two_alpha, self.beta2 = cons.width2, dyn.two_alpha, dyn.beta2

    def terms(self, q: np.ndarray, dq: np.ndarray, gravity: bool) -> tuple[Any, ...]:
        """(M^-1, bias, r_4, J_4, rdot_4, g or None, brace or None) at (q, dq), with brace =
        (r, J, rdot, rdot as 3 floats, C, Cdot, C_q, J_c^T, J_t^T, slip_dir as 3 floats, B,
        M_c, A, a) of the one point (vectors (3,), rows (n,), J (3, n); scalars floats)."""
        model, data, hid = self.model, self.data, self.hand_fid
        pin.computeAllTerms(model, data, q, dq)     # M + J_m, h + g, Jacobians, drift (Eq. 12)
        bias = data.nle + self.D * dq                       # (D + D_m) dq + h + g
        Minv = pin.computeMinverse(model, data, q)
        hand = pin.updateFramePlacement(model, data, hid).translation
        J_hand = pin.getFrameJacobian(model, data, hid, LWA)[:3]
        brace = None
        if self.braced:
            f = self.fid
            r = pin.updateFramePlacement(model, data, f).translation        # Eq. 3
            J = pin.getFrameJacobian(model, data, f, LWA)[:3]              # Eq. 4
            acc = pin.getFrameClassicalAcceleration(model, data, f, LWA).linear
            rdot = J.dot(dq)
            (nx, ny, nz), (ux, uy, uz) = self.n_xyz, self.u_xyz
            r0, r1, r2 = r.tolist()
            v0, v1, v2 = rd = rdot.tolist()
            a0, a1, a2 = acc.tolist()
            C = nx * r0 + ny * r1 + nz * r2 - self.d                     # Eq. 2
            Cdot = nx * v0 + ny * v1 + nz * v2
            drift = nx * a0 + ny * a1 + nz * a2                          # Eq. 12
            Cq = self.normal.dot(J)                                      # dC/dq^T (n,)
            along = ux * v0 + uy * v1 + uz * v2       # sliding velocity: rdot minus its normal
            t0, t1, t2 = v0 - along * ux, v1 - along * uy, v2 - along * uz   # part, Eq. 6
            slip = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            scale = math.sqrt(slip * slip + self.w2)                     # regularised Eq. 6
            s = (t0 / scale, t1 / scale, t2 / scale)
            Jt_T = np.array(s).dot(J)                                    # Eq. 6, 8
            Jc_T = Cq if self.P == 1.0 else Cq * self.P                  # Eq. 5, 7 (x 1 exact)
            stab = self.two_alpha * Cdot + self.beta2 * C                # Baumgarte
            B = Cq.dot(Minv)                                             # Eq. 16
            Mc = float(B.dot(Cq))                                        # Eq. 15
            A = Mc * self.P - float(B.dot(Jt_T)) * self.K                # Eq. 19
            a = float(B.dot(bias)) - (drift + stab)                      # Eq. 17
            brace = (r, J, rdot, rd, C, Cdot, Cq, Jc_T, Jt_T, s, B, Mc, A, a)
        g = pin.computeGeneralizedGravity(model, data, q) if gravity else None
        return Minv, bias, hand, J_hand, J_hand.dot(dq), g, brace


class _PointLoop:
    """The closed loop of one pair of sets with at most one brace point each (every run of one
    brace point, the free arm, a lifted point still braced) as one function.

    :meth:`evaluate` is :meth:`ClosedLoop._evaluate_sets` with its classes' arithmetic written
    out: the model terms of :class:`_PointModel` (Eq. 2-19), the hand term of
    :class:`HandTask` (Eq. 24, 26-27), :meth:`BracingController.torque` (Eq. 23-24) or
    :meth:`FreeController.torque` (Eq. 31), :class:`VoltageLaw` (Eq. 25), then
    :meth:`CoupledDynamics.accelerations` (Eq. 1, 20) and the rates (Eq. 21, 29): the same
    operations in the same order, so the same numbers bit for bit (tests/test_python_engine.py
    compares the two at random states), with a tenth of the Python calls.
    """

    def __init__(self, loop: ClosedLoop, plan: _SetPlan) -> None:
        pr = loop.problem
        self.loop, self.plan = loop, plan
        self.lay, self.n = loop.layout, pr.n
        self.plant = _PointModel(plan.plant)
        self.ctrl = _PointModel(plan.ctrl) if plan.ctrl is not None else None
        self.estimator = pr.estimator
        hand = loop.hand
        self.xyz, self.w = hand.target.per_axis, hand.target.omega
        self.Kp, self.Kd = hand.Kp, hand.Kd
        law = plan.controller
        self.braced = law is not None
        sat = loop.saturation
        self.effort = None if sat is None else sat.effort_Nm
        if law is not None:
            self.Kp_b, self.Kd_b = law.brace_Kp[0], law.brace_Kd[0]
            self.no_rate = np.zeros(3)
            self.fnd, self.weighted = float(law.fn_desired[0]), law.weighted
            self.target = None if plan.targets is None else plan.targets[0]
            self.k = plan.control_idx[0]
        self.gravity_comp = loop.free.gravity_compensation
        vl = loop.voltage_law
        self.Kv, self.current_loop, self.Ki = vl.Kv, vl.current_loop, vl.current_gain
        self.v_low, self.v_high = vl.lower_limit, vl.voltage_limit
        drv = loop.drive
        self.Km = drv.Km
        self.lists = tuple(np.asarray(a, dtype=float).tolist() for a in (
            drv.R, drv.Km, drv.inv_L, drv.D_total))
        self.jsum = loop._joint_sum

    def evaluate(self, t: float, y: np.ndarray, rates: bool
                 ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray, Any]:
        """(dy/dt or None, f_n [N], v [V], the hand r_4 [m], the contact point's position (3,)
        [m] or None) at (t [s], y)."""
        loop, lay, n = self.loop, self.lay, self.n
        theta, dq, i = y[:n], y[n:2 * n], y[2 * n:3 * n]
        q = loop.q_of(theta) if loop._unbounded else theta
        m_plant = loop.payload(t)
        m_ctrl = float(y[lay.m_hat]) if self.estimator else m_plant
        loop.plant.set_payload(m_plant)                     # the plant, Eq. 20-22
        Minv, bias, hand, J_hand, hand_vel, g, brace = self.plant.terms(
            q, dq, self.plan.plant_gravity)
        if self.ctrl is None:                               # the controller's terms
            c_terms = (Minv, bias, hand, J_hand, hand_vel, g, brace)
        else:
            if self.estimator:
                loop.ctrl_arm.set_payload(m_ctrl)
            c_terms = self.ctrl.terms(q, dq, self.plan.ctrl_gravity)
        _, _, c_hand, c_J_hand, c_hand_vel, c_g, c_brace = c_terms
        # the hand term of Eq. 24 / 31: J_4^T [K_p4 (r_d - r_4) + K_d4 (rdot_d - rdot_4)]
        w = self.w
        c, s = math.cos(w * t), math.sin(w * t)
        (x0, u0, w0), (x1, u1, w1), (x2, u2, w2) = self.xyz     # c, rho u, rho v (Eq. 26-27)
        h0, h1, h2 = c_hand.tolist()
        hv0, hv1, hv2 = c_hand_vel.tolist()
        err = np.array((x0 + c * u0 + s * w0 - h0, x1 + c * u1 + s * w1 - h1,
                        x2 + c * u2 + s * w2 - h2))
        rate = np.array((w * (c * w0 - s * u0) - hv0, w * (c * w1 - s * u1) - hv1,
                         w * (c * w2 - s * u2) - hv2))
        p = c_J_hand.T.dot(self.Kp.dot(err) + self.Kd.dot(rate))
        if not self.braced:                                 # Eq. 31 (+ g(q))
            tau = p + c_g if self.gravity_comp else p
        else:                                               # Eq. 23-24, one point
            r, J, rdot, _, _, _, Cq, _, _, _, B, Mc, A, a = c_brace
            if self.target is not None:
                b, db = self.target, self.no_rate
            else:
                bs, dbs = loop.targets(y, m_ctrl)
                b, db = bs[self.k], dbs[self.k]
            p = p + J.T.dot(self.Kp_b.dot(b - r) + self.Kd_b.dot(db - rdot))
            rhs = a - A * self.fnd - float(B.dot(p))                  # a - A f_nd - B p
            # C_q^T M_c^-1 (...) + p (inertia-weighted) or B^+ (...) + p, B^+ = B^T / (B B^T)
            tau = (Cq * (rhs / Mc) if self.weighted else B / float(B.dot(B)) * rhs) + p
        if self.effort is not None:
            tau = np.minimum(np.maximum(tau, -self.effort), self.effort)
        v = self.Kv * tau                                   # Eq. 25 (or a current loop)
        if self.current_loop:
            v = v + self.Km * dq + self.Ki * (tau / self.Km - i)
        if self.v_low is not None and self.v_high is not None:
            v = np.minimum(np.maximum(v, self.v_low), self.v_high)
        tau_m = self.Km * i
        # the plant: f_n of Eq. 1 (after the Painlevé check), theta_ddot of Eq. 20
        if brace is None:
            f, fn = 0.0, NO_FORCE
            if not rates:
                return None, fn, v, hand, None
            ddq = Minv.dot(tau_m - bias)
        else:
            r, _, _, rd, _, Cdot, _, Jc_T, Jt_T, sd, B, Mc, A, a = brace
            K, P = self.plant.K, self.plant.P
            self.plan.plant.check_margin(A, Mc * P)
            f = (a - float(B.dot(tau_m))) / A
            fn = np.array([f])
            if not rates:
                return None, fn, v, hand, r
            ddq = Minv.dot(tau_m - bias + (Jc_T - Jt_T * K) * f)
        # the joint-wise rest in floats (numpy's operations element by element, and its sums
        # of fewer than 8 terms, which are left to right)
        R_, Km_, iL_, D_ = self.lists
        jsum = self.jsum
        il, dql, vl = i.tolist(), dq.tolist(), v.tolist()
        out = dql + ddq.tolist()
        out += [(vj - Rj * ij - Kj * dj) * Lj                          # Eq. 21
                for vj, ij, dj, Rj, Kj, Lj in zip(vl, il, dql, R_, Km_, iL_, strict=True)]
        if loop.observer is not None:
            tau_c = (Jc_T - Jt_T * K) * f if brace is not None else np.zeros(n)
            dp, dm, _ = loop.observer.rates(q, dq, tau_m, tau_c, y[lay.p_hat], m_ctrl)
            out += dp.tolist()
            out.append(dm)
        if lay.online:
            dbs = loop.targets(y, m_ctrl)[1]
            for k in lay.online:
                out += dbs[k].tolist()
        fric = work = 0.0
        if brace is not None:           # friction loss and normal-force work [W]
            s0, s1, s2 = sd
            v0, v1, v2 = rd
            fric = K * f * (s0 * v0 + s1 * v1 + s2 * v2)
            work = f * P * Cdot
        out += [vj * ij for vj, ij in zip(vl, il, strict=True)]      # Eq. 29
        out += [jsum([Rj * ij * ij for Rj, ij in zip(R_, il, strict=True)]),
                jsum([Dj * dj * dj for Dj, dj in zip(D_, dql, strict=True)]), fric, work]
        return np.array(out), fn, v, hand, (None if brace is None else brace[0])


class ClosedLoop:
    """The closed-loop right-hand side of one problem for given contact and control sets.

    Args:
        problem: the run.
        fused: evaluate sets of at most one brace point each with :class:`_PointLoop` (the
            same numbers, faster); False: with the classes of the equations only (the
            reference the tests compare the fused loop with).
    """

    def __init__(self, problem: Problem, fused: bool = True) -> None:
        pr = self.problem = problem
        self.fused = fused
        self.layout = Layout(problem)
        self.drive = DriveParameters(D=pr.D.copy(), Km=pr.Km.copy(), R=pr.R.copy(),
                                     L=pr.L.copy(), Jm=np.asarray(pr.model.armature).copy(),
                                     Dm=np.zeros(pr.n), Kv=pr.Kv.copy())
        self.plant = _PayloadArm(problem)
        self.ctrl_arm = _PayloadArm(problem) if pr.estimator else self.plant
        surfaces = [PlaneSurface(tuple(nv), float(d))
                    for nv, d in zip(pr.normals, pr.offsets, strict=True)]
        self.constraint = BraceConstraint([int(f) for f in pr.brace_fids], surfaces,
                                          [float(k) for k in pr.friction_K], pr.slip_width_mps)
        target = CircleTarget.from_vectors(pr.circle_center_m, pr.circle_u_m, pr.circle_v_m,
                                           pr.circle_omega)
        self.hand = HandTask(target, pr.hand_Kp, pr.hand_Kd)
        sat = Saturation(pr.effort_limit_Nm, pr.voltage_limit_V) if pr.saturate else None
        self.saturation = sat
        self.voltage_law = VoltageLaw(pr.Kv, pr.Km, pr.current_loop_gain_V_per_A,
                                      pr.voltage_limit_V if pr.saturate else None)
        self.free = FreeController(self.hand, pr.Kv, pr.free_gravity_compensation, sat)
        self.observer = (PayloadObserver(_PayloadArm(problem).model, pr.payload_fid, pr.D,
                                         ObserverGains(pr.observer_gain_per_s,
                                                       pr.estimate_time_constant_s,
                                                       pr.estimate_max_kg))
                         if pr.estimator else None)
        self.maps = {k: PlacementMap(pr.placement_payload_kg, pr.placement_target_m[k])
                     for k in self.layout.online}
        self._dyn: dict[tuple[int, Points], CoupledDynamics] = {}
        self._ctrl: dict[Points, BracingController] = {}
        self._plans: dict[tuple[Points, Points], _SetPlan] = {}
        # continuous joints: q = (cos theta, sin theta) at these coordinates (problem.py)
        self._unbounded = bool(np.any(pr.joint_unbounded))
        qi = np.asarray(pr.joint_q_index, dtype=int)
        unb = np.asarray(pr.joint_unbounded, dtype=bool)
        self._q_plain, self._theta_plain = qi[~unb], np.flatnonzero(~unb)
        self._q_cos, self._theta_cos = qi[unb], np.flatnonzero(unb)
        self._normal_len = [float(np.linalg.norm(s.n)) for s in self.constraint.surfaces]
        # numpy's sum of joint-wise terms: left to right below 8 terms, pairwise from 8 on
        self._joint_sum: Callable[[list[float]], float] = (
            sum if pr.n < 8 else lambda terms: float(np.sum(terms)))
        #: the integration segment being run (a, b, m(a+), m(b-)); None outside a run
        self.segment: tuple[float, float, float, float] | None = None
        self.sample_data = self.plant.model.createData()

    # ---------------------------------------------------------------------------- pieces
    def dynamics(self, arm: _PayloadArm, points: Points) -> CoupledDynamics:
        """Eq. 20-22 on ``arm`` with the brace points ``points`` (cached per set)."""
        key = (id(arm), points)
        if key not in self._dyn:
            pr = self.problem
            cons = self.constraint.subset(list(points)) if points else None
            robot = SimpleNamespace(model=arm.model, hand_fid=arm.hand_fid, n=pr.n)
            self._dyn[key] = CoupledDynamics(robot, self.drive, cons,  # type: ignore[arg-type]
                                             pr.baumgarte_alpha, pr.baumgarte_beta,
                                             pr.painleve_ratio)
        return self._dyn[key]

    def controller(self, points: Points) -> BracingController:
        if points not in self._ctrl:
            pr, idx = self.problem, list(points)
            self._ctrl[points] = BracingController(self.hand, pr.fn_desired_N[idx],
                                                   pr.brace_Kp[idx], pr.brace_Kd[idx], pr.Kv,
                                                   pr.weighted_inverse, self.saturation)
        return self._ctrl[points]

    def payload(self, t: float) -> float:
        """The plant payload m(t) [kg] inside the current segment (see :mod:`bracing.problem`);
        outside it (a single evaluation, not a run), in the segment that holds t."""
        seg = self.segment
        if seg is None or not seg[0] <= t <= seg[1]:
            seg = next((s for s in self.problem.segments() if s[0] <= t <= s[1]),
                       self.problem.segments()[-1])
        a, b, ma, mb = seg
        return ma if b <= a else ma + (mb - ma) * (t - a) / (b - a)

    def targets(self, y: np.ndarray, m_ctrl: float) -> tuple[np.ndarray, np.ndarray]:
        """Brace targets b_k (p, 3) [m] and their rates [m/s]."""
        pr, lay = self.problem, self.layout
        b = pr.brace_target_m.copy()
        db = np.zeros_like(b)
        for k in lay.online:
            b[k] = y[lay.b[k]]
            db[k] = target_rate(b[k], self.maps[k].target(m_ctrl),
                                pr.placement_time_constant_s, pr.placement_speed_mps)
        return b, db

    def q_of(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio's q (nq,) of the joint angles theta (n,) [rad] (see :mod:`bracing.problem`)."""
        if not self._unbounded:
            return theta
        q = np.empty(self.problem.nq)
        q[self._q_plain] = theta[self._theta_plain]
        th = theta[self._theta_cos]
        q[self._q_cos], q[self._q_cos + 1] = np.cos(th), np.sin(th)
        return q

    def plan(self, contact: Points, control: Points) -> _SetPlan:
        """The dynamics, controller and constants of one pair of sets (cached)."""
        key = (contact, control)
        plan = self._plans.get(key)
        if plan is None:
            pr, idx = self.problem, list(control)
            gravity = pr.free_gravity_compensation and not control
            if pr.estimator:
                ctrl: CoupledDynamics | None = self.dynamics(self.ctrl_arm, control)
            else:
                ctrl = self.dynamics(self.plant, control) if control != contact else None
            plan = self._plans[key] = _SetPlan(
                plant=self.dynamics(self.plant, contact), ctrl=ctrl,
                controller=self.controller(control) if control else None, control_idx=idx,
                targets=(None if self.layout.online else pr.brace_target_m[idx].copy()),
                plant_gravity=gravity and not pr.estimator, ctrl_gravity=gravity, point=None)
            if self.fused and len(contact) <= 1 and len(control) <= 1:
                plan = self._plans[key] = plan._replace(point=_PointLoop(self, plan))
        return plan

    # ------------------------------------------------------------------------- the rates
    def derivative(self, t: float, y: np.ndarray, contact: Points, control: Points
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dy/dt, f_n [N] of the contact points, v [V]) at (t [s], y)."""
        plan = self._plans.get((contact, control)) or self.plan(contact, control)
        if plan.point is not None:
            out, fn, v, _, _ = plan.point.evaluate(t, y, True)
        else:
            out, fn, v, _ = self._evaluate_sets(plan, t, y, True)
        assert out is not None
        return out, fn, v

    def outputs(self, t: float, y: np.ndarray, contact: Points, control: Points
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """(f_n [N] of the contact points, v [V], the hand r_4 (3,) [m], the contact points'
        positions (len(contact), 3) [m] or None) at (t [s], y): what an output sample needs,
        without the rates."""
        plan = self._plans.get((contact, control)) or self.plan(contact, control)
        if plan.point is not None:
            _, fn, v, hand, r = plan.point.evaluate(t, y, False)
            return fn, v, hand, None if r is None else r.reshape(1, 3)
        _, fn, v, st = self._evaluate_sets(plan, t, y, False)
        return fn, v, st.hand, None if st.brace is None else st.brace.r

    def _evaluate_sets(self, plan: _SetPlan, t: float, y: np.ndarray, rates: bool
                       ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, StateTerms]:
        """The closed loop at (t [s], y) for the sets of ``plan``: (dy/dt, or None without
        ``rates``, f_n [N], v [V], the plant's terms)."""
        pr, lay = self.problem, self.layout
        theta, dq, i = y[lay.theta], y[lay.dtheta], y[lay.i]
        q = self.q_of(theta) if self._unbounded else theta
        m_plant = self.payload(t)
        m_ctrl = float(y[lay.m_hat]) if pr.estimator else m_plant
        # the plant (Eq. 20-22) with the points in contact
        self.plant.set_payload(m_plant)
        st = plan.plant.terms(q, dq, gravity=plan.plant_gravity)
        # the controller's terms: its payload, the points it braces
        if plan.ctrl is None:
            st_c = st
        else:
            if pr.estimator:
                self.ctrl_arm.set_payload(m_ctrl)
            st_c = plan.ctrl.terms(q, dq, gravity=plan.ctrl_gravity)
        if plan.controller is None:
            tau = self.free.torque(t, st_c)                                # Eq. 31
        elif plan.targets is not None:                                     # fixed braces
            tau = plan.controller.torque(t, st_c, plan.targets)            # Eq. 23-24
        else:
            b, db = self.targets(y, m_ctrl)
            idx = plan.control_idx
            tau = plan.controller.torque(t, st_c, b[idx], db[idx])
        v = self.voltage_law.voltage(tau, dq, i)                    # Eq. 25 (or a current loop)
        tau_m = self.drive.torque(i)
        ddq, fn = plan.plant.accelerations(st, tau_m)              # Eq. 1, 20 (Painlevé)
        if not rates:
            return None, fn, v, st
        parts = [dq, ddq, self.drive.current_rate(v, i, dq)]      # Eq. 21
        if self.observer is not None:
            bt = st.brace
            tau_c = ((bt.Jc_T - bt.Jt_T * bt.K).dot(fn) if bt is not None
                     else np.zeros(pr.n))
            dp, dm, _ = self.observer.rates(q, dq, tau_m, tau_c, y[lay.p_hat], m_ctrl)
            parts += [dp, np.array([dm])]
        if lay.online:
            db = self.targets(y, m_ctrl)[1]
            parts += [db[k] for k in lay.online]
        parts += [v * i, self._loss_rates(st, fn, i, dq)]          # Eq. 29
        return np.concatenate(parts), fn, v, st

    def _loss_rates(self, st: StateTerms, fn: np.ndarray, i: np.ndarray,
                    dq: np.ndarray) -> np.ndarray:
        """R i^2, (D + D_m) dq^2, friction loss and normal-force work [W]."""
        drv = self.drive
        fric = work = 0.0
        b = st.brace
        if b is not None:   # (sums, not dot products: the integrator's error norm sees these)
            fric = float((b.K * fn * (b.slip_dir * b.rdot).sum(axis=1)).sum())
            work = float((fn * b.P * b.Cdot).sum())
        return np.array([(drv.R * i * i).sum(), (drv.D_total * dq * dq).sum(), fric, work])

    # ---------------------------------------------------------------- contact geometry
    def gap(self, k: int, y: np.ndarray) -> float:
        """Height [m] of brace point k above its surface, C / |n| of Eq. 2."""
        model, data = self.plant.model, self.sample_data
        pin.framesForwardKinematics(model, data, self.q_of(y[self.layout.theta]))
        r = data.oMf[int(self.problem.brace_fids[k])].translation
        return self.constraint.surfaces[k].residual(r) / self._normal_len[k]

    def impact(self, t: float, y: np.ndarray, points: Points) -> np.ndarray:
        """The state after a plastic impact of the points in contact ``points``."""
        lay = self.layout
        q = self.q_of(y[lay.theta])
        self.plant.set_payload(self.payload(t))
        dyn = self.dynamics(self.plant, points)
        before = y[lay.dtheta].copy()
        out = y.copy()
        out[lay.dtheta] = dyn.impact(dyn.terms(q, before), before)
        if self.observer is not None:   # the impulse is part of the measured contact torque
            out[lay.p_hat] += (self.observer.momentum(q, out[lay.dtheta])
                               - self.observer.momentum(q, before))
        return out

    def initial_state(self) -> np.ndarray:
        pr, lay = self.problem, self.layout
        y = np.zeros(lay.size)
        y[lay.theta] = pr.theta0
        if pr.estimator:
            y[lay.m_hat] = pr.estimate_initial_kg
            # p_hat(0) = M_0 theta_dot(0) = 0
        for k in lay.online:
            y[lay.b[k]] = pr.brace_target_m[k]
        return y


class Recorder:
    """The output samples (the arrays of :class:`bracing.problem.Samples`), NaN until set.

    A sample keeps the state y itself; :meth:`columns` cuts theta, theta_dot, i, the
    energies, the estimate and the brace targets out of the states at the end.
    """

    def __init__(self, loop: ClosedLoop, progress: Callable[[float], None] | None) -> None:
        pr = loop.problem
        N, p = len(pr.t_out), pr.p
        self.loop, self.progress = loop, progress
        nan = np.nan
        self.states = np.full((N, loop.layout.size), nan)
        self.cols: dict[str, np.ndarray] = {
            "v": np.full((N, pr.n), nan), "fn": np.full((N, p if pr.braced else 0), nan),
            "hand": np.full((N, 3), nan), "hand_d": np.full((N, 3), nan),
            "brace": np.full((N, p, 3), nan), "constraint": np.full((N, p), nan),
            "payload_kg": np.full(N, nan),
        }
        self.recorded = np.zeros(N, dtype=bool)
        self.reached = 0
        self.planes = [(sf.n, sf.offset_m, length) for sf, length in
                       zip(loop.constraint.surfaces, loop._normal_len, strict=True)]

    def record(self, k: int, t: float, y: np.ndarray, contact: Points, control: Points) -> None:
        loop, pr, c = self.loop, self.loop.problem, self.cols
        fn, v, hand, contact_r = loop.outputs(t, y, contact, control)
        self.states[k] = y
        self.recorded[k] = True
        c["v"][k] = v
        if len(contact) == pr.p:                    # f_n of every point, 0 N while lifted
            c["fn"][k] = fn
        elif pr.braced:
            full = np.zeros(pr.p)
            full[list(contact)] = fn
            c["fn"][k] = full
        c["hand"][k] = hand                         # the plant's terms hold the hand ...
        c["hand_d"][k] = loop.hand.target.reference(t)
        if pr.p:
            if contact_r is not None and len(contact) == pr.p:   # ... and every brace point
                points = contact_r
            else:
                model, data = loop.plant.model, loop.sample_data
                pin.framesForwardKinematics(model, data, loop.q_of(y[loop.layout.theta]))
                points = np.array([data.oMf[int(fid)].translation for fid in pr.brace_fids])
            c["brace"][k] = points
            c["constraint"][k] = np.nan
            for j in contact:               # C / |n| of Eq. 2 (PlaneSurface.residual / |n|)
                nrm, d, length = self.planes[j]
                c["constraint"][k, j] = float(nrm @ points[j] - d) / length
        c["payload_kg"][k] = loop.payload(t)
        self.reached = max(self.reached, k)
        if self.progress is not None:
            self.progress(t)

    def columns(self, count: int) -> dict[str, np.ndarray]:
        """The arrays of the first ``count`` samples, as :class:`Samples` names them."""
        lay, pr = self.loop.layout, self.loop.problem
        Y = self.states[:count]
        out = {name: col[:count] for name, col in self.cols.items()}
        out.update(theta=Y[:, lay.theta].copy(), dtheta=Y[:, lay.dtheta].copy(),
                   i=Y[:, lay.i].copy(), energy_in=Y[:, lay.energy].copy(),
                   losses=Y[:, lay.losses].copy(),
                   payload_est_kg=(Y[:, lay.m_hat].copy() if pr.estimator
                                   else np.full(count, np.nan)))
        targets = np.full((count, pr.p, 3), np.nan)           # b_k: fixed, or the state's
        targets[self.recorded[:count]] = pr.brace_target_m
        for k in lay.online:
            targets[:, k] = Y[:, lay.b[k]]
        out["brace_target"] = targets
        return out

    def stop_at(self, t_s: float) -> None:
        """The run ends at t_s [s]: drop the samples after it."""
        keep = int(np.searchsorted(self.loop.problem.t_out, t_s + 1e-12, side="right")) - 1
        self.reached = max(0, min(self.reached, keep))


def run(problem: Problem, progress: Callable[[float], None] | None = None, *,
        fused: bool = True) -> Samples:
    """Solve ``problem`` (see :mod:`bracing.problem`) and return its samples (``fused``: see
    :class:`ClosedLoop`)."""
    loop = ClosedLoop(problem, fused)
    rec = Recorder(loop, progress)
    t_out = problem.t_out
    y = loop.initial_state()
    stats = IntegratorStats()
    events = ContactEvents(loop, t_out, rec.record, problem.braced)
    stop_reason, stop_message = None, ""
    t0 = time.perf_counter()
    try:
        events.record_start(y)
        for a, b, ma, mb in problem.segments():
            loop.segment = (a, b, ma, mb)
            y = events.integrate(a, y, b, stats)
    except PainleveStop as exc:
        stop_reason, stop_message = "painleve", str(exc)
    except LiftOffStop as exc:
        rec.stop_at(exc.t_s)
        stop_reason, stop_message = "lift_off", str(exc)
    except (StepCollapse, FloatingPointError, np.linalg.LinAlgError) as exc:
        stop_reason, stop_message = "diverged", f"diverged: {exc}"
    wall = time.perf_counter() - t0
    if stop_reason is not None:
        stop_message += f" (stopped at t = {t_out[rec.reached]:.2f} s)"
    last = rec.reached + 1
    cols: dict[str, Any] = rec.columns(last)
    return Samples(t=t_out[:last].copy(), **cols, events=events.events, stop_reason=stop_reason,
                   stop_message=stop_message, steps=stats.steps, rejected=stats.rejected,
                   evaluations=stats.evaluations, jacobians=0, engine="python",
                   wall_time_s=wall)
