"""Build a simulation from a scenario, integrate Eq. 22 under the controller, record the result.

The state integrated is (q, dq, i) plus running integrals of the power terms: electrical input
v_j i_j per joint (Eq. 29), resistive loss R i^2, viscous loss (D + D_m) dq^2, sliding-friction
loss and the work of the normal force (non-zero only through the constraint stabilisation). They
make the energies of Eq. 29-30, 34-35 exact integrals along the solution and let the tests close
the power balance.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from bracing import kernel
from bracing.constraint import BraceConstraint, PlaneSurface
from bracing.control import BracingController, CircleTarget, FreeController, HandTask, PDGains
from bracing.dynamics import CoupledDynamics, PainleveStop, StateTerms
from bracing.errors import InvalidParameter, ScenarioError, UnreachableError
from bracing.ik import IKTarget, solve_initial_pose
from bracing.integrate import IntegratorStats, StepCollapse, dopri5
from bracing.model import LWA, BracePointSpec, RobotModel
from bracing.motor import DriveParameters
from bracing.scenario import Scenario

Controller = BracingController | FreeController


@dataclass
class SimulationResult:
    """Samples of one run, every array over the N output times.

    Attributes:
        scenario: the scenario run.
        t: times (N,) [s].
        q, dq: joint angles (N, n) [rad], velocities [rad/s].
        i: motor currents (N, n) [A].
        v: motor voltages (N, n) [V].
        fn: brace forces (N, p) [N] (0 while a brace is lifted, absent for a free arm).
        hand, hand_d: hand position and its target (N, 3) [m].
        brace: brace point positions (N, p, 3) [m].
        constraint: brace constraint residuals C / |n| (N, p) [m] (NaN when not braced).
        energy_in: running electrical input per joint (N, n) [J] (Eq. 29).
        losses: running R i^2, viscous, friction loss and normal-force work (N, 4) [J].
        stop_reason: None for a complete run, else ``painleve``, ``lift_off`` or ``diverged``.
        stop_message: a one-line reason.
        events: lift-off and touch-down events ({"t_s", "type", "brace"}).
        stats: integrator counters.
        wall_time_s: seconds spent integrating (without building the model).
    """

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    i: np.ndarray
    v: np.ndarray
    fn: np.ndarray
    hand: np.ndarray
    hand_d: np.ndarray
    brace: np.ndarray
    constraint: np.ndarray
    energy_in: np.ndarray
    losses: np.ndarray
    stop_reason: str | None = None
    stop_message: str = ""
    events: list[dict[str, Any]] = field(default_factory=list)
    stats: IntegratorStats = field(default_factory=IntegratorStats)
    wall_time_s: float = 0.0
    hand_axes: tuple[int, ...] = (1, 2)

    @property
    def n(self) -> int:
        return int(self.q.shape[1])

    @property
    def p(self) -> int:
        return int(self.fn.shape[1])

    def summary(self) -> dict[str, Any]:
        """The run's headline numbers (see :mod:`bracing.metrics`)."""
        from bracing.metrics import summarize

        return summarize(self)


class Simulation:
    """A scenario made concrete: robot, drives, brace constraint, controller and initial state.

    Args:
        scenario: the validated scenario.
        robot: an already loaded robot to reuse (its payload is set from the scenario).
    """

    def __init__(self, scenario: Scenario, robot: RobotModel | None = None) -> None:
        self.scenario = sc = scenario
        specs = [BracePointSpec(frame=b.frame, link=b.link, point_m=tuple(b.point_m))  # type: ignore[arg-type]
                 for b in sc.braces]
        if robot is None:
            robot = RobotModel(sc.robot, sc.hand_frame, specs,
                               payload_frame=sc.payload_frame or None,
                               locked_joints=sc.locked_joints)
        self.robot = robot
        robot.set_payload_mass(sc.payload_kg)
        n = robot.n
        self.drive = DriveParameters.from_paper(n, **{k: getattr(sc.motor, k) for k in (
            "D", "Kt", "R", "L", "Im", "k", "dm", "Km", "Jm", "Dm", "Kv")})
        axis = robot.planar_axis()
        self.plane_rows: tuple[int, int] | None = None
        if axis is not None and np.max(np.abs(axis)) > 1 - 1e-9:
            a = int(np.argmax(np.abs(axis)))
            self.plane_rows = tuple(r for r in range(3) if r != a)  # type: ignore[assignment]
        pin.forwardKinematics(robot.model, robot.data, pin.neutral(robot.model))
        self._plane_origin = robot.data.oMi[1].translation.copy()
        axes = tuple(sc.hand.axes) or (self.plane_rows if self.plane_rows else (0, 1, 2))
        for a in axes:
            if a not in (0, 1, 2):
                raise ScenarioError(f"hand.axes: axes are 0 (x), 1 (y), 2 (z); got {list(axes)}")
        self.hand_axes = tuple(axes)
        # target circle (Eq. 26-27)
        center = self.world_point(sc.target.center_m, "target.center_m")
        if self.plane_rows is not None and len(sc.target.center_m) == 2:
            u, v = np.zeros(3), np.zeros(3)
            u[self.plane_rows[0]], v[self.plane_rows[1]] = 1.0, 1.0
        else:
            u, v = np.asarray(sc.target.u, float), np.asarray(sc.target.v, float)
            if u.shape != (3,) or v.shape != (3,) or abs(u @ v) > 1e-9 or \
                    abs(np.linalg.norm(u) - 1) > 1e-9 or abs(np.linalg.norm(v) - 1) > 1e-9:
                raise ScenarioError("target.u, target.v: need two orthonormal 3-vectors")
        self.target = CircleTarget(tuple(center), sc.target.radius_m, sc.target.period_s,  # type: ignore[arg-type]
                                   tuple(u), tuple(v))  # type: ignore[arg-type]
        self.hand_task = HandTask(self.target, PDGains(sc.hand.kp, sc.hand.kd), self.hand_axes)
        self._circle = np.array([self.target._c, self.target._ru, self.target._rv,
                                 [self.target.omega, 0.0, 0.0]])   # for the compiled kernel
        # brace points (Eq. 2-13)
        surfaces = []
        for k, b in enumerate(sc.braces):
            try:
                surfaces.append(PlaneSurface(tuple(b.normal), b.surface_offset_m))  # type: ignore[arg-type]
            except InvalidParameter as exc:
                raise InvalidParameter(f"braces[{k}].{exc}") from None
        self.surfaces = surfaces
        self.full_constraint = BraceConstraint(robot.brace_fids, surfaces,
                                               [b.friction_K for b in sc.braces],
                                               sc.numerics.slip_width_mps)
        self.braced = sc.mode == "braced" and robot.p > 0
        if sc.mode == "braced" and robot.p == 0:
            raise ScenarioError("mode: 'braced' needs at least one entry in braces")
        self.brace_targets = np.array([
            self.world_point(b.target_m if b.target_m is not None else b.initial_m,
                             f"braces[{k}].target_m") if (b.target_m or b.initial_m) is not None
            else np.full(3, np.nan) for k, b in enumerate(sc.braces)]).reshape(-1, 3)
        self.fn_desired = np.array([b.fn_desired_N for b in sc.braces], dtype=float)
        self.brace_gains = [PDGains(b.kp, b.kd) for b in sc.braces]
        select = np.zeros(3)
        select[list(self.hand_axes)] = 1.0
        self.brace_proj = np.array([np.diag(select) @ (np.eye(3) - np.outer(s.unit_normal,
                                                                             s.unit_normal))
                                    for s in surfaces]).reshape(-1, 3, 3)
        self._dyn_cache: dict[tuple[int, ...], tuple[CoupledDynamics, Controller]] = {}
        self._rates_cache: dict[tuple[int, ...], Callable[..., tuple[np.ndarray,
                                                                      np.ndarray]]] = {}
        self.q0 = self.initial_pose()

    # ------------------------------------------------------------------------------ geometry
    def world_point(self, vec: Any, field_name: str) -> np.ndarray:
        """A scenario position [m] in the world: (y, z) in the arm's plane, or (x, y, z)."""
        arr = np.asarray(vec, dtype=float)
        if arr.shape == (2,):
            if self.plane_rows is None:
                raise ScenarioError(
                    f"{field_name}: the robot is spatial; give 3 coordinates (x, y, z) in m")
            out = self._plane_origin.copy()
            out[list(self.plane_rows)] = arr
            return out
        if arr.shape == (3,):
            return arr
        raise ScenarioError(f"{field_name}: need 2 (planar) or 3 coordinates in m, got {vec}")

    def initial_pose(self) -> np.ndarray:
        sc, robot = self.scenario, self.robot
        if sc.initial_q_rad:
            q0 = np.asarray(sc.initial_q_rad, dtype=float)
            if q0.shape != (robot.n,):
                raise ScenarioError(f"initial_q_rad: need {robot.n} angles, got {len(q0)}")
        else:
            targets = []
            for k, (b, fid) in enumerate(zip(sc.braces, robot.brace_fids, strict=True)):
                if b.initial_m is None:
                    if self.braced:
                        raise ScenarioError(f"braces[{k}].initial_m: needed to place the arm")
                    continue
                pos = self.world_point(b.initial_m, f"braces[{k}].initial_m")
                targets.append(IKTarget(f"braces[{k}].initial_m", fid, pos))
            hand0 = self.world_point(sc.hand.initial_m, "hand.initial_m")
            targets.append(IKTarget("hand.initial_m", robot.hand_fid, hand0))
            if self.braced:
                for k, t in enumerate(targets[:-1]):
                    off = self.surfaces[k].residual(t.position) / np.linalg.norm(
                        self.surfaces[k].n)
                    if abs(off) > 1e-9:
                        raise UnreachableError(
                            f"braces[{k}].initial_m: {np.round(t.position, 4).tolist()} is "
                            f"{off:+.4g} m off its surface n·r = d; a brace starts on it")
            q0 = solve_initial_pose(robot, targets, self.plane_rows, sc.ik_branch)
        if self.braced:
            for k, fid in enumerate(robot.brace_fids):
                off = self.surfaces[k].residual(robot.frame_position(q0, fid)) / np.linalg.norm(
                    self.surfaces[k].n)
                if abs(off) > 1e-6:
                    raise UnreachableError(
                        f"braces[{k}]: the brace point is {off:+.4g} m off its surface at t = 0")
        return q0

    # ------------------------------------------------------------------------- active sets
    def system(self, active: tuple[int, ...]) -> tuple[CoupledDynamics, Controller]:
        """Dynamics and controller with the brace points ``active`` in contact."""
        if active not in self._dyn_cache:
            num = self.scenario.numerics
            if active:
                cons = self.full_constraint.subset(list(active))
                dyn = CoupledDynamics(self.robot, self.drive, cons, num.baumgarte_alpha,
                                      num.baumgarte_beta, num.painleve_ratio)
                ctrl: Controller = BracingController(
                    self.hand_task, self.fn_desired[list(active)],
                    self.brace_targets[list(active)], [self.brace_gains[k] for k in active],
                    self.brace_proj[list(active)], self.drive.Kv)
            else:
                dyn = CoupledDynamics(self.robot, self.drive, None)
                ctrl = FreeController(self.hand_task, self.drive.Kv)
            self._dyn_cache[active] = (dyn, ctrl)
        return self._dyn_cache[active]

    # ------------------------------------------------------------------------------- run
    def run(self, progress: Callable[[float], None] | None = None) -> SimulationResult:
        """Integrate from 0 to ``duration_s``; ``progress(t)`` is called at every output time."""
        sc, n, p = self.scenario, self.robot.n, self.robot.p
        num = sc.numerics
        n_out = int(round(sc.duration_s / sc.output_dt_s))
        t_out = np.linspace(0.0, n_out * sc.output_dt_s, n_out + 1)
        nq = 3 * n
        y0 = np.zeros(nq + n + 4)
        y0[:n] = self.q0
        active: list[tuple[int, ...]] = [tuple(range(p)) if self.braced else ()]
        events: list[dict[str, Any]] = []
        last_fn: list[np.ndarray] = [np.zeros(0)]

        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            out = np.empty(y.shape)
            last_fn[0] = self.rates_function(active[0])(t, y[:n], y[n:2 * n], y[2 * n:nq],
                                                         out)[0]
            return out

        N = len(t_out)
        rec = {
            "q": np.full((N, n), np.nan), "dq": np.full((N, n), np.nan),
            "i": np.full((N, n), np.nan), "v": np.full((N, n), np.nan),
            "fn": np.full((N, p if self.braced else 0), np.nan),
            "hand": np.full((N, 3), np.nan), "hand_d": np.full((N, 3), np.nan),
            "brace": np.full((N, p, 3), np.nan), "constraint": np.full((N, p), np.nan),
            "energy_in": np.full((N, n), np.nan), "losses": np.full((N, 4), np.nan),
        }
        reached = [0]

        scratch = np.empty_like(y0)

        def on_sample(k: int, t: float, y: np.ndarray) -> None:
            q, dq, i = y[:n], y[n:2 * n], y[2 * n:nq]
            fn, v = self.rates(active[0], t, q, dq, i, scratch)
            dyn = self.system(active[0])[0]
            rec["q"][k], rec["dq"][k], rec["i"][k], rec["v"][k] = q, dq, i, v
            if self.braced:
                full = np.zeros(p)
                full[list(active[0])] = fn
                rec["fn"][k] = full
            rec["hand"][k] = dyn.data.oMf[self.robot.hand_fid].translation
            rec["hand_d"][k] = self.target.position(t)[0]
            for j, fid in enumerate(self.robot.brace_fids):
                r = pin.updateFramePlacement(dyn.model, dyn.data, fid).translation
                rec["brace"][k, j] = r
                if j in active[0]:
                    rec["constraint"][k, j] = self.surfaces[j].residual(r) / np.linalg.norm(
                        self.surfaces[j].n)
            rec["energy_in"][k] = y[nq:nq + n]
            rec["losses"][k] = y[nq + n:]
            reached[0] = k
            if progress is not None:
                progress(t)

        def on_step(t: float, y: np.ndarray) -> np.ndarray | None:
            if not self.braced:
                return None
            cur = active[0]
            fn = last_fn[0]
            lifted = [cur[j] for j in range(len(cur)) if fn.size and fn[j] < 0.0]
            if lifted:
                for k in lifted:
                    events.append({"t_s": float(t), "type": "lift_off", "brace": k})
                if sc.lift_off == "stop":
                    raise _LiftOff(f"lift-off: brace {lifted} force went below 0 N at "
                                   f"t = {t:.4f} s")
                active[0] = tuple(k for k in cur if k not in lifted)
                return y.copy()
            # touch-down of lifted points: plastic impact, then back in contact
            down = []
            for k in range(p):
                if k in cur:
                    continue
                r = self.robot.frame_position(y[:n], self.robot.brace_fids[k])
                if self.surfaces[k].residual(r) < 0.0:
                    down.append(k)
            if not down:
                return None
            y = y.copy()
            y[n:2 * n] = self._impact(y[:n], y[n:2 * n], down)
            active[0] = tuple(sorted(cur + tuple(down)))
            for k in down:
                events.append({"t_s": float(t), "type": "touch_down", "brace": k})
            return y

        stats = IntegratorStats()
        stop_reason, stop_message = None, ""
        t0 = time.perf_counter()
        try:
            dopri5(rhs, y0, t_out, rtol=num.rtol, atol=num.atol, max_step=num.max_step_s,
                   on_sample=on_sample, on_step=on_step, stats=stats)
        except PainleveStop as exc:
            stop_reason, stop_message = "painleve", str(exc)
        except _LiftOff as exc:
            stop_reason, stop_message = "lift_off", str(exc)
        except (StepCollapse, FloatingPointError, np.linalg.LinAlgError) as exc:
            stop_reason, stop_message = "diverged", f"diverged: {exc}"
        wall = time.perf_counter() - t0
        if stop_reason is not None:
            stop_message += f" (stopped at t = {t_out[reached[0]]:.2f} s)"
        last = reached[0] + 1
        return SimulationResult(
            scenario=sc, t=t_out[:last], **{k: v[:last] for k, v in rec.items()},
            stop_reason=stop_reason, stop_message=stop_message, events=events, stats=stats,
            wall_time_s=wall, hand_axes=self.hand_axes)

    def rates(self, active: tuple[int, ...], t: float, q: np.ndarray, dq: np.ndarray,
              i: np.ndarray, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The closed-loop right-hand side, fused: Pinocchio terms, then one compiled call.

        Fills ``out`` with (dq, ddq, di/dt, v_j i_j, R i^2, (D + D_m) dq^2, friction loss,
        normal-force work) and returns (f_n [N], v [V]). Same equations as
        :meth:`CoupledDynamics.rates` with the controller's voltage, without building the
        intermediate records.
        """
        return self.rates_function(active)(t, q, dq, i, out)

    def rates_function(self, active: tuple[int, ...]) -> Callable[..., tuple[np.ndarray,
                                                                              np.ndarray]]:
        """:meth:`rates` for one set of braces in contact, with every constant bound once."""
        fn = self._rates_cache.get(active)
        if fn is None:
            fn = self._rates_cache[active] = self._make_rates(active)
        return fn

    def _make_rates(self, active: tuple[int, ...]) -> Callable[..., tuple[np.ndarray,
                                                                           np.ndarray]]:
        dyn, ctrl = self.system(active)
        model, data, drv, task = dyn.model, dyn.data, self.drive, self.hand_task
        hid, circle = self.robot.hand_fid, self._circle
        all_terms, minverse = pin.computeAllTerms, pin.computeMinverse
        placement, jacobian = pin.updateFramePlacement, pin.getFrameJacobian
        drive_consts = (drv.D_total, drv.Km, drv.R, drv.inv_L, drv.Kv, task._kp, task._kd,
                        circle)
        if not active:
            free = kernel.free_rates

            def free_rates(t: float, q: np.ndarray, dq: np.ndarray, i: np.ndarray,
                           out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                all_terms(model, data, q, dq)
                Minv = minverse(model, data, q)
                hand = placement(model, data, hid).translation
                v = free(out, Minv, data.nle, dq, i, *drive_consts, t, hand,
                         jacobian(model, data, hid, LWA)[:3])
                return _NO_FORCE, v

            return free_rates
        assert isinstance(ctrl, BracingController) and dyn.constraint is not None
        cons = dyn.constraint
        fids = list(enumerate(cons.frame_ids))
        r = np.empty((cons.p, 3))                   # reused: only read inside the kernel call
        Js = np.empty((cons.p, 3, self.robot.n))
        acc = np.empty((cons.p, 3))
        surface = (cons.normals, cons.unit_normals, cons.offsets, cons.P, cons.K, cons.width2,
                   dyn.alpha, dyn.beta2)
        control = (ctrl._kp_proj, ctrl._kd_proj, ctrl.brace_targets, ctrl.fn_desired)
        classical = pin.getFrameClassicalAcceleration
        braced, ratio = kernel.braced_rates, dyn.painleve_ratio

        def braced_rates(t: float, q: np.ndarray, dq: np.ndarray, i: np.ndarray,
                         out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            all_terms(model, data, q, dq)
            Minv = minverse(model, data, q)
            hand = placement(model, data, hid).translation
            J_hand = jacobian(model, data, hid, LWA)[:3]
            for k, fid in fids:
                r[k] = placement(model, data, fid).translation
                Js[k] = jacobian(model, data, fid, LWA)[:3]
                acc[k] = classical(model, data, fid, LWA).linear
            fn, v, a_min, r_min = braced(out, Minv, data.nle, dq, i, *drive_consts, t, hand,
                                         J_hand, *surface, r, Js, acc, *control)
            if not a_min > ratio * r_min:
                dyn.check_margin(a_min, r_min)
            return fn, v

        return braced_rates

    def _impact(self, q: np.ndarray, dq: np.ndarray, points: list[int]) -> np.ndarray:
        """Plastic impact of brace points ``points``: remove their approach velocity along the
        normal with the impulse that the inertia M + J_m would take (no bounce)."""
        dyn, _ = self.system(tuple(points))
        st = dyn.terms(q, dq)
        assert st.brace is not None
        Cq, Minv = st.brace.Cq, st.Minv
        approach = np.minimum(Cq @ dq, 0.0)
        lam = np.linalg.solve(Cq @ Minv @ Cq.T, approach)
        return dq - Minv @ Cq.T @ lam

    def terms_at(self, q: np.ndarray, dq: np.ndarray) -> StateTerms:
        """Model terms at a state, with every brace point in contact when braced."""
        return self.system(tuple(range(self.robot.p)) if self.braced else ())[0].terms(q, dq)


class _LiftOff(Exception):
    pass


_NO_FORCE = np.zeros(0)


def simulate(scenario: Scenario, progress: Callable[[float], None] | None = None
             ) -> SimulationResult:
    """Build and run a scenario (see :class:`Simulation`)."""
    return Simulation(scenario).run(progress)
