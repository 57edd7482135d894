"""The closed loop as one right-hand side dy/dt = f(t, y) (the Python twin of
``src/closed_loop.cpp``): the plant of Eq. 1 and 20-22 with the brace points in contact, the
controller of Eq. 23-25 / 31 with the points it braces and its own payload (m(t) or the estimate),
the payload estimator, the online and seeking brace placement, the current sensors' noise and the
energy quadratures of Eq. 29-30 and the power balance (:mod:`bracing.problem` states every
equation).

:class:`ClosedLoop` composes the classes of the equations (:mod:`bracing.constraint`,
:mod:`bracing.dynamics`, :mod:`bracing.motor`, :mod:`bracing.control`, :mod:`bracing.estimator`,
:mod:`bracing.placement`): it is the readable reference. A pair of contact/control sets with at
most one brace point each (every run with one brace point, the free arm, a lifted point still
braced) is evaluated by its fast copy, :class:`bracing.closed_loop_fused.FusedPointLoop` (the same
operations in the same order, so the same numbers bit for bit, at a third of the cost), unless
``fused=False``; tests/test_python_engine.py holds the copy to the classes.

State y = (theta (n), theta_dot (n), i (n), [p_hat (n), m_hat (1)] with the estimator,
[b_k (3) per online or seeking brace], E_in (n), losses (4)) (:class:`Layout`; the C++ core's
order).
Names: q is Pinocchio's configuration (:meth:`ClosedLoop.q_of`), dtheta the joint rates.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from bracing.closed_loop_fused import FusedPointLoop
from bracing.constraint import BraceConstraint, PlaneSurface
from bracing.control import (
    BracingController,
    CircleTarget,
    FreeController,
    HandTarget,
    HandTask,
    LimitBarrier,
    PathTarget,
    Saturation,
)
from bracing.dynamics import CoupledDynamics, PayloadArm, StateTerms
from bracing.estimator import ObserverGains, PayloadObserver
from bracing.motor import DriveParameters, VoltageLaw
from bracing.placement import PlacementMap, placement_rate
from bracing.problem import Problem
from bracing.rigid_body import positions
from bracing.sensors import SensorNoise

Points = tuple[int, ...]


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
        # the braces whose target is a state: online (the map) or seeking (the planner's goal)
        self.online = [int(j) for j in np.flatnonzero(np.logical_or(problem.online,
                                                                     problem.seek))]
        self.b = {j: slice(k + 3 * c, k + 3 * c + 3) for c, j in enumerate(self.online)}
        k += 3 * len(self.online)
        self.energy = slice(k, k + n)
        self.losses = slice(k + n, k + n + 4)
        self.size = k + n + 4



class SetPlan(NamedTuple):
    """What one pair of contact and control sets needs at every evaluation (built once).

    Attributes:
        plant: Eq. 20-22 on the plant with the points in contact.
        ctrl: the controller's model terms with the points it braces, or None when they are
            the plant's (no estimator and control = contact).
        controller: Eq. 23-25 for the braced points, or None (the free law, Eq. 31).
        control_idx: the braced points (indices into the problem's brace points).
        targets: their fixed targets b_k (len(control), 3) [m], or None when one is online.
        plant_gravity, ctrl_gravity: evaluate g(q) in the plant's / the controller's terms.
        point: with at most one point in each set, the fused copy of this closed loop
            (:class:`~bracing.closed_loop_fused.FusedPointLoop`, the same arithmetic), else None.
    """

    plant: CoupledDynamics
    ctrl: CoupledDynamics | None
    controller: BracingController | None
    control_idx: list[int]
    targets: np.ndarray | None
    plant_gravity: bool
    ctrl_gravity: bool
    point: FusedPointLoop | None


class ClosedLoop:
    """The closed-loop right-hand side of one problem for given contact and control sets (the
    C++ core's ``ClosedLoop``).

    Args:
        problem: the run.
        fused: evaluate sets of at most one brace point each with their fast copy,
            :class:`~bracing.closed_loop_fused.FusedPointLoop` (the same numbers bit for bit, a
            third of the cost); False: with the classes of the equations only, the reference
            (tests/test_python_engine.py compares the two).
    """

    def __init__(self, problem: Problem, fused: bool = True) -> None:
        pr = self.problem = problem
        self.fused = fused
        self.layout = Layout(problem)
        self.drive = DriveParameters(D=pr.D.copy(), Km=pr.Km.copy(), R=pr.R.copy(),
                                     L=pr.L.copy(), Jm=np.asarray(pr.model.armature).copy(),
                                     Dm=np.zeros(pr.n), Kv=pr.Kv.copy())
        self.plant = PayloadArm(pr.model, pr.hand_fid, pr.payload_fid)
        self.ctrl_arm = (PayloadArm(pr.model, pr.hand_fid, pr.payload_fid) if pr.estimator
                         else self.plant)
        surfaces = [PlaneSurface(tuple(nv), float(d))
                    for nv, d in zip(pr.normals, pr.offsets, strict=True)]
        self.constraint = BraceConstraint([int(f) for f in pr.brace_fids], surfaces,
                                          [float(k) for k in pr.friction_K], pr.slip_width_mps)
        # the friction the controller believes (its Eq. 19); the plant's when they agree
        self.ctrl_constraint = (self.constraint if np.array_equal(pr.control_friction_K,
                                                                  pr.friction_K)
                                else BraceConstraint([int(f) for f in pr.brace_fids], surfaces,
                                                     [float(k) for k in pr.control_friction_K],
                                                     pr.slip_width_mps))
        # the current sensors: i_meas = i + sigma n(t) (bracing/sensors.py)
        self.noise = (SensorNoise(int(pr.noise_seed), pr.n, float(pr.noise_dt_s))
                      if pr.current_noise_A > 0 else None)
        target: HandTarget = (
            PathTarget(tuple(pr.target_t_s.tolist()), pr.target_coeffs) if len(pr.target_t_s)
            else CircleTarget.from_vectors(pr.circle_center_m, pr.circle_u_m, pr.circle_v_m,
                                           pr.circle_omega))
        self.hand = HandTask(target, pr.hand_Kp, pr.hand_Kd)
        sat = Saturation(pr.effort_limit_Nm, pr.voltage_limit_V) if pr.saturate else None
        self.saturation = sat
        self.voltage_law = VoltageLaw(pr.Kv, pr.Km, pr.current_loop_gain_V_per_A,
                                      pr.voltage_limit_V if pr.saturate else None)
        #: the null-space posture torque of the joint limits, or None (problem.py)
        self.avoid = (LimitBarrier(pr.limit_gain, pr.limit_lower, pr.limit_upper,
                                   pr.limit_margin) if pr.limit_avoidance else None)
        self.free = FreeController(self.hand, pr.Kv, pr.free_gravity_compensation, sat,
                                   self.avoid)
        self.observer = (PayloadObserver(PayloadArm(pr.model, pr.hand_fid, pr.payload_fid).model,
                                         pr.payload_fid, pr.D,
                                         ObserverGains(pr.observer_gain_per_s,
                                                       pr.estimate_time_constant_s,
                                                       pr.estimate_max_kg))
                         if pr.estimator else None)
        self.maps = {k: PlacementMap(pr.placement_payload_kg, pr.placement_target_m[k])
                     for k in np.flatnonzero(pr.online).tolist()}
        #: the seeking braces' goals g_k (3,) [m]; the engine sets them at the re-plan instants
        self.goals = {k: np.array(pr.brace_target_m[k], dtype=float)
                      for k in np.flatnonzero(pr.seek).tolist()}
        self._dyn: dict[tuple[int, int, Points], CoupledDynamics] = {}
        self._ctrl: dict[Points, BracingController] = {}
        self._plans: dict[tuple[Points, Points], SetPlan] = {}
        # continuous joints: q = (cos theta, sin theta) at these coordinates (problem.py)
        self._unbounded = bool(np.any(pr.joint_unbounded))
        qi = np.asarray(pr.joint_q_index, dtype=int)
        unb = np.asarray(pr.joint_unbounded, dtype=bool)
        self._q_plain, self._theta_plain = qi[~unb], np.flatnonzero(~unb)
        self._q_cos, self._theta_cos = qi[unb], np.flatnonzero(unb)
        self._normal_len = [float(np.linalg.norm(s.n)) for s in self.constraint.surfaces]
        #: the integration segment being run (a, b, m(a+), m(b-)); None outside a run
        self.segment: tuple[float, float, float, float] | None = None
        self.sample_data = self.plant.model.createData()

    # ---------------------------------------------------------------------------- pieces
    def dynamics(self, arm: PayloadArm, points: Points,
                 constraint: BraceConstraint | None = None) -> CoupledDynamics:
        """Eq. 20-22 on ``arm`` with the brace points ``points`` of ``constraint`` (the plant's
        by default; cached per set)."""
        full = self.constraint if constraint is None else constraint
        key = (id(arm), id(full), points)
        if key not in self._dyn:
            pr = self.problem
            cons = full.subset(list(points)) if points else None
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
                                                   pr.weighted_inverse, self.saturation,
                                                   self.avoid)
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
            goal = self.goals[k] if k in self.goals else self.maps[k].target(m_ctrl)
            db[k] = placement_rate(b[k], goal, pr.placement_time_constant_s,
                                   pr.placement_speed_mps)
        return b, db

    def measured_current(self, t: float, i: np.ndarray) -> np.ndarray:
        """The currents the controller reads at t [s]: i + sigma n(t) [A] (i without noise)."""
        if self.noise is None:
            return i
        return i + self.problem.current_noise_A * np.array(self.noise.at(t))

    def q_of(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio's q (nq,) of the joint angles theta (n,) [rad] (see :mod:`bracing.problem`)."""
        if not self._unbounded:
            return theta
        q = np.empty(self.problem.nq)
        q[self._q_plain] = theta[self._theta_plain]
        th = theta[self._theta_cos]
        q[self._q_cos], q[self._q_cos + 1] = np.cos(th), np.sin(th)
        return q

    def plan(self, contact: Points, control: Points) -> SetPlan:
        """The dynamics, controller and constants of one pair of sets (cached)."""
        key = (contact, control)
        plan = self._plans.get(key)
        if plan is None:
            pr, idx = self.problem, list(control)
            gravity = pr.free_gravity_compensation and not control
            own = self.ctrl_constraint
            if pr.estimator:
                ctrl: CoupledDynamics | None = self.dynamics(self.ctrl_arm, control, own)
            elif control != contact or own is not self.constraint:
                ctrl = self.dynamics(self.plant, control, own)
            else:
                ctrl = None
            plan = self._plans[key] = SetPlan(
                plant=self.dynamics(self.plant, contact), ctrl=ctrl,
                controller=self.controller(control) if control else None, control_idx=idx,
                targets=(None if self.layout.online else pr.brace_target_m[idx].copy()),
                plant_gravity=gravity and not pr.estimator, ctrl_gravity=gravity, point=None)
            if self.fused and len(contact) <= 1 and len(control) <= 1:
                plan = self._plans[key] = plan._replace(point=FusedPointLoop(self, plan))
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

    def _evaluate_sets(self, plan: SetPlan, t: float, y: np.ndarray, rates: bool
                       ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, StateTerms]:
        """The closed loop at (t [s], y) for the sets of ``plan``: (dy/dt, or None without
        ``rates``, f_n [N], v [V], the plant's terms)."""
        pr, lay = self.problem, self.layout
        dtheta, i = y[lay.dtheta], y[lay.i]
        q, m_ctrl, st, st_c = self._terms(plan, t, y)
        tau = self._command(plan, t, y, st_c, m_ctrl)                       # Eq. 23-24 / 31
        i_meas = self.measured_current(t, i)                # what the controller reads
        v = self.voltage_law.voltage(tau, dtheta, i_meas)    # Eq. 25 (or a current loop)
        tau_m = self.drive.torque(i)                                       # Eq. 20
        ddtheta, fn = plan.plant.accelerations(st, tau_m)                  # Eq. 1, 20 (Painlevé)
        if not rates:
            return None, fn, v, st
        parts = [dtheta, ddtheta, self.drive.current_rate(v, i, dtheta)]  # Eq. 21
        if self.observer is not None:
            bt = st.brace
            tau_c = ((bt.Jc_T - bt.Jt_T * bt.K).dot(fn) if bt is not None
                     else np.zeros(pr.n))
            dp, dm, _ = self.observer.rates(q, dtheta, self.drive.torque(i_meas), tau_c,
                                            y[lay.p_hat], m_ctrl)
            parts += [dp, np.array([dm])]
        if lay.online:
            db = self.targets(y, m_ctrl)[1]
            parts += [db[k] for k in lay.online]
        parts += [v * i, self._loss_rates(st, fn, i, dtheta)]              # Eq. 29
        return np.concatenate(parts), fn, v, st

    def _command(self, plan: SetPlan, t: float, y: np.ndarray, st_c: StateTerms,
                 m_ctrl: float) -> np.ndarray:
        """The torque command tau [N·m] of the controller's terms ``st_c`` (Eq. 23-24, or the
        free law of Eq. 31), clipped with ``saturate``."""
        theta = y[self.layout.theta] if self.avoid is not None else None
        if plan.controller is None:
            return self.free.torque(t, st_c, theta)                        # Eq. 31
        if plan.targets is not None:                                       # fixed braces
            return plan.controller.torque(t, st_c, plan.targets, None, theta)   # Eq. 23-24
        b, db = self.targets(y, m_ctrl)
        idx = plan.control_idx
        return plan.controller.torque(t, st_c, b[idx], db[idx], theta)

    def _terms(self, plan: SetPlan, t: float, y: np.ndarray
               ) -> tuple[np.ndarray, float, StateTerms, StateTerms]:
        """(Pinocchio's q, the controller's payload [kg], the plant's terms with the points in
        contact, the controller's with its payload and the points it braces) at (t [s], y)."""
        pr, lay = self.problem, self.layout
        theta, dtheta = y[lay.theta], y[lay.dtheta]
        q = self.q_of(theta) if self._unbounded else theta
        m_plant = self.payload(t)
        m_ctrl = float(y[lay.m_hat]) if pr.estimator else m_plant
        # the plant (Eq. 20-22) with the points in contact
        self.plant.set_payload(m_plant)
        st = plan.plant.terms(q, dtheta, gravity=plan.plant_gravity)
        # the controller's terms: its payload, the points it braces
        if plan.ctrl is None:
            return q, m_ctrl, st, st
        if pr.estimator:
            self.ctrl_arm.set_payload(m_ctrl)
        return q, m_ctrl, st, plan.ctrl.terms(q, dtheta, gravity=plan.ctrl_gravity)

    def command(self, t: float, y: np.ndarray, contact: Points, control: Points) -> np.ndarray:
        """The controller's torque command tau [N·m] at (t [s], y) for these sets, by the
        classes of the equations (the fused copy gives the same numbers)."""
        plan = self._plans.get((contact, control)) or self.plan(contact, control)
        _, m_ctrl, _, st_c = self._terms(plan, t, y)
        return self._command(plan, t, y, st_c, m_ctrl)

    def _loss_rates(self, st: StateTerms, fn: np.ndarray, i: np.ndarray,
                    dtheta: np.ndarray) -> np.ndarray:
        """R i^2, (D + D_m) theta_dot^2, friction loss and normal-force work [W]."""
        drv = self.drive
        fric = work = 0.0
        b = st.brace
        if b is not None:   # (sums, not dot products: the integrator's error norm sees these)
            fric = float((b.K * fn * (b.slip_dir * b.rdot).sum(axis=1)).sum())
            work = float((fn * b.P * b.Cdot).sum())
        return np.array([(drv.R * i * i).sum(), (drv.D_total * dtheta * dtheta).sum(), fric,
                         work])

    # ---------------------------------------------------------------- contact geometry
    def gap(self, k: int, y: np.ndarray) -> float:
        """Height [m] of brace point k above its surface, C / |n| of Eq. 2."""
        r = positions(self.plant.model, self.sample_data, self.q_of(y[self.layout.theta]),
                      [int(self.problem.brace_fids[k])])[0]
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
        """y(0) of :mod:`bracing.problem` ("Initial state"): with ``current_from_command``,
        i_j(0) = tau_j(0) / K_m,j, tau(0) the command at the initial state and sets."""
        pr, lay = self.problem, self.layout
        y = np.zeros(lay.size)
        y[lay.theta] = pr.theta0
        if pr.estimator:
            y[lay.m_hat] = pr.estimate_initial_kg
            # p_hat(0) = M_0 theta_dot(0) = 0
        for k in lay.online:
            y[lay.b[k]] = pr.brace_target_m[k]
        start = np.asarray(pr.current_from_command, dtype=bool)
        if start.any():
            sets = tuple(range(pr.p)) if pr.braced else ()
            tau = self.command(0.0, y, sets, sets)
            y[lay.i] = np.where(start, tau / pr.Km, 0.0)
        return y
