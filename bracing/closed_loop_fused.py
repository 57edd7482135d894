"""The fast copy of :class:`bracing.closed_loop.ClosedLoop` for a pair of contact and control sets
with at most one brace point each (every run with one brace point, the free arm, a lifted point
still braced): the closed loop of Eq. 1-31 as one function.

This is not a second model. :class:`FusedPointLoop` is :meth:`ClosedLoop._evaluate_sets` with the
arithmetic of its classes written out by hand: the rigid-body and brace terms of
:class:`~bracing.dynamics.CoupledDynamics` (Eq. 2-19, :class:`FusedPointTerms`), the hand term of
:class:`~bracing.control.HandTask` (Eq. 24, 26-27), :func:`~bracing.control.bracing_torque`
(Eq. 23) or :class:`~bracing.control.FreeController` (Eq. 31), the saturation,
:class:`~bracing.motor.VoltageLaw` (Eq. 25), :meth:`~bracing.dynamics.CoupledDynamics.accelerations`
(Eq. 1, 20), the current rate (Eq. 21) and the quadratures (Eq. 29). The same operations in the
same order, the point's scalars as Python floats and its (3,) vectors as three floats where that
saves a numpy call (an operation on floats is the IEEE operation numpy applies element by
element; numpy's sums of fewer than 8 terms are left to right): so the same numbers bit for bit
(the adaptive step sequence follows the last bits of the rates), with a tenth of the Python
calls, a third of the cost of a run.

The classes are the reference: change an equation there, then here, and
tests/test_python_engine.py (random states for every feature this copy covers, and whole runs)
says whether the copy still gives their numbers. ``ClosedLoop(problem, fused=False)`` and
``bracing.engines.python.run(problem, fused=False)`` run the classes only. The C++ core has no
such copy: it is the compiled route.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from bracing.control import CircleTarget, limit_torque, null_space_rows
from bracing.dynamics import NO_FORCE, CoupledDynamics
from bracing.model import LWA

if TYPE_CHECKING:
    from bracing.closed_loop import ClosedLoop, SetPlan


class FusedPointTerms:
    """The fast copy of :meth:`CoupledDynamics.terms` (the rigid-body terms and Eq. 2-19) of one
    dynamics with at most one brace point: the same operations in the same order (so the same
    numbers, bit for bit), the point's scalars as Python floats and its (3,) vectors as three
    floats where that saves a numpy call (numpy's sums of three products are left to right)."""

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

    def terms(self, q: np.ndarray, dtheta: np.ndarray, gravity: bool) -> tuple[Any, ...]:
        """(M^-1, bias, r_4, J_4, rdot_4, g or None, brace or None) at (q, dtheta), with brace =
        (r, J, rdot, rdot as 3 floats, C, Cdot, C_q, J_c^T, J_t^T, slip_dir as 3 floats, B,
        M_c, A, a) of the one point (vectors (3,), rows (n,), J (3, n); scalars floats)."""
        model, data, hid = self.model, self.data, self.hand_fid
        pin.computeAllTerms(model, data, q, dtheta)   # M + J_m, h + g, Jacobians, drift
        bias = data.nle + self.D * dtheta                 # (D + D_m) theta_dot + h + g
        Minv = pin.computeMinverse(model, data, q)
        hand = pin.updateFramePlacement(model, data, hid).translation
        J_hand = pin.getFrameJacobian(model, data, hid, LWA)[:3]
        brace = None
        if self.braced:
            f = self.fid
            r = pin.updateFramePlacement(model, data, f).translation        # Eq. 3
            J = pin.getFrameJacobian(model, data, f, LWA)[:3]              # Eq. 4
            acc = pin.getFrameClassicalAcceleration(model, data, f, LWA).linear
            rdot = J.dot(dtheta)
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
        return Minv, bias, hand, J_hand, J_hand.dot(dtheta), g, brace


class FusedPointLoop:
    """The fast copy of the closed loop of one pair of sets with at most one brace point each
    (see the module docstring).

    :meth:`evaluate` is :meth:`ClosedLoop._evaluate_sets` with its classes' arithmetic written
    out: the model terms of :class:`FusedPointTerms` (Eq. 2-19), the hand term of
    :class:`~bracing.control.HandTask` (Eq. 24, 26-27), ``BracingController.torque``
    (Eq. 23-24) or ``FreeController.torque`` (Eq. 31), ``VoltageLaw`` (Eq. 25), then
    ``CoupledDynamics.accelerations`` (Eq. 1, 20) and the rates (Eq. 21, 29): the same
    operations in the same order, so the same numbers bit for bit (tests/test_python_engine.py
    compares the two at random states), with a tenth of the Python calls.
    """

    def __init__(self, loop: ClosedLoop, plan: SetPlan) -> None:
        pr = loop.problem
        self.loop, self.plan = loop, plan
        self.lay, self.n = loop.layout, pr.n
        self.plant = FusedPointTerms(plan.plant)
        self.ctrl = FusedPointTerms(plan.ctrl) if plan.ctrl is not None else None
        self.estimator = pr.estimator
        hand = loop.hand
        # the circle's arithmetic is written out (hand_errors); a path is evaluated by its class
        self.path = None if isinstance(hand.target, CircleTarget) else hand.target
        if isinstance(hand.target, CircleTarget):
            self.xyz, self.w = hand.target.per_axis, hand.target.omega
        self.Kp, self.Kd = hand.Kp, hand.Kd
        self.avoid = loop.avoid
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
        # numpy's sum of joint-wise terms: left to right below 8 terms, pairwise from 8 on
        self.jsum: Callable[[list[float]], float] = (
            sum if pr.n < 8 else lambda terms: float(np.sum(terms)))

    def hand_errors(self, t: float, hand: np.ndarray, hand_vel: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(r_d - r_4 [m], rdot_d - rdot_4 [m/s]) at t [s]: the circle's arithmetic of
        :meth:`~bracing.control.CircleTarget.errors` written out, or a path's own."""
        if self.path is not None:
            return self.path.errors(t, hand, hand_vel)
        w = self.w
        c, s = math.cos(w * t), math.sin(w * t)
        (x0, u0, w0), (x1, u1, w1), (x2, u2, w2) = self.xyz   # c, rho u, rho v (Eq. 26-27)
        h0, h1, h2 = hand.tolist()
        hv0, hv1, hv2 = hand_vel.tolist()
        return (np.array((x0 + c * u0 + s * w0 - h0, x1 + c * u1 + s * w1 - h1,
                          x2 + c * u2 + s * w2 - h2)),
                np.array((w * (c * w0 - s * u0) - hv0, w * (c * w1 - s * u1) - hv1,
                          w * (c * w2 - s * u2) - hv2)))

    def evaluate(self, t: float, y: np.ndarray, rates: bool
                 ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray, Any]:
        """(dy/dt or None, f_n [N], v [V], the hand r_4 [m], the contact point's position (3,)
        [m] or None) at (t [s], y)."""
        loop, lay, n = self.loop, self.lay, self.n
        theta, dtheta, i = y[:n], y[n:2 * n], y[2 * n:3 * n]
        q = loop.q_of(theta) if loop._unbounded else theta
        m_plant = loop.payload(t)
        m_ctrl = float(y[lay.m_hat]) if self.estimator else m_plant
        loop.plant.set_payload(m_plant)                     # the plant, Eq. 20-22
        Minv, bias, hand, J_hand, hand_vel, g, brace = self.plant.terms(
            q, dtheta, self.plan.plant_gravity)
        if self.ctrl is None:                               # the controller's terms
            c_terms = (Minv, bias, hand, J_hand, hand_vel, g, brace)
        else:
            if self.estimator:
                loop.ctrl_arm.set_payload(m_ctrl)
            c_terms = self.ctrl.terms(q, dtheta, self.plan.ctrl_gravity)
        _, _, c_hand, c_J_hand, c_hand_vel, c_g, c_brace = c_terms
        # the hand term of Eq. 24 / 31: J_4^T [K_p4 (r_d - r_4) + K_d4 (rdot_d - rdot_4)]
        err, rate = self.hand_errors(t, c_hand, c_hand_vel)
        p = c_J_hand.T.dot(self.Kp.dot(err) + self.Kd.dot(rate))
        c_Minv = c_terms[0]
        if not self.braced:                                 # Eq. 31 (+ g(q))
            if self.avoid is not None:                      # + the posture term
                p = p + limit_torque(self.avoid, theta, c_Minv,
                                     null_space_rows(c_J_hand, self.Kp, []))
            tau = p + c_g if self.gravity_comp else p
        else:                                               # Eq. 23-24, one point
            r, J, rdot, _, _, _, Cq, _, _, _, B, Mc, A, a = c_brace
            if self.target is not None:
                b, db = self.target, self.no_rate
            else:
                bs, dbs = loop.targets(y, m_ctrl)
                b, db = bs[self.k], dbs[self.k]
            p = p + J.T.dot(self.Kp_b.dot(b - r) + self.Kd_b.dot(db - rdot))
            if self.avoid is not None:                      # + the posture term
                p = p + limit_torque(self.avoid, theta, c_Minv,
                                     null_space_rows(c_J_hand, self.Kp, [(J, self.Kp_b, Cq)]))
            rhs = a - A * self.fnd - float(B.dot(p))                  # a - A f_nd - B p
            # C_q^T M_c^-1 (...) + p (inertia-weighted) or B^+ (...) + p, B^+ = B^T / (B B^T)
            tau = (Cq * (rhs / Mc) if self.weighted else B / float(B.dot(B)) * rhs) + p
        if self.effort is not None:
            tau = np.minimum(np.maximum(tau, -self.effort), self.effort)
        i_meas = loop.measured_current(t, i)                # what the controller reads
        v = self.Kv * tau                                   # Eq. 25 (or a current loop)
        if self.current_loop:
            v = v + self.Km * dtheta + self.Ki * (tau / self.Km - i_meas)
        if self.v_low is not None and self.v_high is not None:
            v = np.minimum(np.maximum(v, self.v_low), self.v_high)
        tau_m = self.Km * i
        # the plant: f_n of Eq. 1 (after the Painlevé check), theta_ddot of Eq. 20
        if brace is None:
            f, fn = 0.0, NO_FORCE
            if not rates:
                return None, fn, v, hand, None
            ddtheta = Minv.dot(tau_m - bias)
        else:
            r, _, _, rd, _, Cdot, _, Jc_T, Jt_T, sd, B, Mc, A, a = brace
            K, P = self.plant.K, self.plant.P
            self.plan.plant.check_margin(A, Mc * P)
            f = (a - float(B.dot(tau_m))) / A
            fn = np.array([f])
            if not rates:
                return None, fn, v, hand, r
            ddtheta = Minv.dot(tau_m - bias + (Jc_T - Jt_T * K) * f)
        # the joint-wise rest in floats (numpy's operations element by element, and its sums
        # of fewer than 8 terms, which are left to right)
        R_, Km_, iL_, D_ = self.lists
        jsum = self.jsum
        il, dql, vl = i.tolist(), dtheta.tolist(), v.tolist()
        out = dql + ddtheta.tolist()
        out += [(vj - Rj * ij - Kj * dj) * Lj                          # Eq. 21
                for vj, ij, dj, Rj, Kj, Lj in zip(vl, il, dql, R_, Km_, iL_, strict=True)]
        if loop.observer is not None:
            tau_c = (Jc_T - Jt_T * K) * f if brace is not None else np.zeros(n)
            dp, dm, _ = loop.observer.rates(q, dtheta, self.Km * i_meas, tau_c, y[lay.p_hat],
                                            m_ctrl)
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
