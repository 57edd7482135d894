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
from bracing.errors import InvalidParameter, ScenarioError, SingularBrace, UnreachableError
from bracing.ik import IKTarget, chain_reach, solve_initial_pose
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
        events: contact events ({"t_s", "type", "brace"}), type ``lift_off``, ``touch_down`` or
            ``released`` (the controller lets a lifted point go, ``lift_off_gap_m``).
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
                               locked_joints=sc.locked_joints, hand_point_m=sc.hand.point_m)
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
        self.target = CircleTarget(tuple(center), sc.target.radius_m,
                                   sc.target.period_s, tuple(u), tuple(v))  # type: ignore[arg-type]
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
        projs = []
        for k, (b, surf) in enumerate(zip(sc.braces, surfaces, strict=True)):
            axes_k = tuple(b.axes) if b.axes else self.hand_axes
            if any(a not in (0, 1, 2) for a in axes_k):
                raise ScenarioError(
                    f"braces[{k}].axes: axes are 0 (x), 1 (y), 2 (z); got {list(b.axes)}")
            select = np.zeros(3)
            select[list(axes_k)] = 1.0
            # the brace position term of Eq. 24 acts within the surface, on the chosen axes
            projs.append(np.diag(select) @ (np.eye(3) - np.outer(surf.unit_normal,
                                                                 surf.unit_normal)))
        self.brace_proj = np.array(projs).reshape(-1, 3, 3)
        self._dyn_cache: dict[tuple[int, ...], tuple[CoupledDynamics, Controller]] = {}
        self._rates_cache: dict[tuple[tuple[int, ...], tuple[int, ...]],
                                Callable[..., tuple[np.ndarray, np.ndarray]]] = {}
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

    def check_surfaces(self) -> None:
        """Refuse brace surfaces that a brace point can never lie on (or never move along).

        A planar arm moves its points in its plane only, so a normal perpendicular to that
        plane leaves C(q) of Eq. 2 constant (dC/dq = 0). And a plane farther from the first
        joint than the links up to the brace point reach cannot be touched at all.
        """
        robot = self.robot
        for k, (surf, fid) in enumerate(zip(self.surfaces, robot.brace_fids, strict=True)):
            label = robot.brace_specs[k].label
            un = surf.unit_normal
            if self.plane_rows is not None and np.linalg.norm(un[list(self.plane_rows)]) < 1e-9:
                plane = "-".join("xyz"[r] for r in self.plane_rows)
                raise SingularBrace(
                    f"braces[{k}].normal: {list(surf.normal)} is perpendicular to the arm's "
                    f"{plane} plane of motion; no joint moves brace point '{label}' along it")
            dist = abs(surf.residual(self._plane_origin)) / float(np.linalg.norm(surf.n))
            reach = chain_reach(robot, None, fid)
            if dist > reach + 1e-9:
                raise UnreachableError(
                    f"braces[{k}]: brace point '{label}' cannot be on its surface n·r = d: the "
                    f"plane is {dist:.3f} m from the first joint, the point reaches "
                    f"{reach:.3f} m at most")

    def ik_seed(self) -> np.ndarray | None:
        """Seed of the spatial inverse kinematics: ``ik_seed_q_rad``, else the SRDF default."""
        sc, robot = self.scenario, self.robot
        if sc.ik_seed_q_rad:
            seed = np.asarray(sc.ik_seed_q_rad, dtype=float)
            if seed.shape != (robot.n,):
                raise ScenarioError(
                    f"ik_seed_q_rad: need {robot.n} angles for robot '{robot.source.name}', got "
                    f"{len(seed)}")
            return seed
        return robot.reference_q

    def initial_pose(self) -> np.ndarray:
        """q(0) [rad]: ``initial_q_rad``, or inverse kinematics from the initial brace points
        and hand position (docs/assumptions.md, decision 7)."""
        sc, robot = self.scenario, self.robot
        if self.braced:
            self.check_surfaces()
        if sc.initial_q_rad:
            q0 = np.asarray(sc.initial_q_rad, dtype=float)
            if q0.shape != (robot.n,):
                raise ScenarioError(f"initial_q_rad: need {robot.n} angles, got {len(q0)}")
            lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
            out = [j for j in range(robot.n) if not lo[j] - 1e-9 <= q0[j] <= hi[j] + 1e-9]
            if out:
                j = out[0]
                raise ScenarioError(
                    f"initial_q_rad[{j}]: {q0[j]:.4g} rad is outside the limits "
                    f"[{lo[j]:.4g}, {hi[j]:.4g}] of joint '{robot.model.names[j + 1]}'")
        else:
            targets = []
            for k, (b, fid) in enumerate(zip(sc.braces, robot.brace_fids, strict=True)):
                if b.initial_m is None:
                    if self.braced:
                        raise ScenarioError(f"braces[{k}].initial_m: needed to place the arm")
                    continue
                pos = self.world_point(b.initial_m, f"braces[{k}].initial_m")
                if self.braced:
                    off = self.surfaces[k].residual(pos) / np.linalg.norm(self.surfaces[k].n)
                    if abs(off) > 1e-9:
                        raise UnreachableError(
                            f"braces[{k}].initial_m: {np.round(pos, 4).tolist()} is "
                            f"{off:+.4g} m off its surface n·r = d; a brace starts on it")
                targets.append(IKTarget(f"braces[{k}].initial_m", fid, pos))
            hand0 = self.world_point(sc.hand.initial_m, "hand.initial_m")
            targets.append(IKTarget("hand.initial_m", robot.hand_fid, hand0))
            q0 = solve_initial_pose(robot, targets, self.plane_rows, sc.ik_branch,
                                    seed=self.ik_seed())
        if self.braced:
            pin.computeJointJacobians(robot.model, robot.data, q0)
            pin.updateFramePlacements(robot.model, robot.data)
            for k, fid in enumerate(robot.brace_fids):
                surf = self.surfaces[k]
                off = surf.residual(robot.data.oMf[fid].translation) / np.linalg.norm(surf.n)
                if abs(off) > 1e-6:
                    raise UnreachableError(
                        f"braces[{k}]: the brace point is {off:+.4g} m off its surface at t = 0")
                Cq = surf.unit_normal @ pin.getFrameJacobian(robot.model, robot.data, fid,
                                                             LWA)[:3]
                if np.linalg.norm(Cq) < 1e-9:
                    raise SingularBrace(
                        f"braces[{k}]: at the initial pose no joint moves brace point "
                        f"'{robot.brace_specs[k].label}' along its surface normal")
            if robot.p > 1:
                Cq_all = np.array([self.surfaces[k].unit_normal @ robot.frame_jacobian(q0, fid)
                                   for k, fid in enumerate(robot.brace_fids)])
                if np.linalg.matrix_rank(Cq_all, tol=1e-9) < robot.p:
                    raise SingularBrace(
                        "braces: at the initial pose the brace constraints are dependent "
                        "(dC/dq has rank < p); their forces cannot be set one by one")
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
                    self.brace_proj[list(active)], self.drive.Kv,
                    weighted=self.scenario.pseudo_inverse == "inertia_weighted")
            else:
                dyn = CoupledDynamics(self.robot, self.drive, None)
                ctrl = FreeController(self.hand_task, self.drive.Kv)
            self._dyn_cache[active] = (dyn, ctrl)
        return self._dyn_cache[active]

    # ------------------------------------------------------------------------------- run
    def run(self, progress: Callable[[float], None] | None = None) -> SimulationResult:
        """Integrate from 0 to ``duration_s``; ``progress(t)`` is called at every output time.

        The contact is unilateral. When the force f_n of a brace point in contact would fall
        below 0 N it lifts off; a lifted point whose gap to its surface falls below 0 touches
        down with a plastic impact. Both times are located to 1e-9 s inside the integration
        step (the step is re-integrated, regula falsi on f_n or the gap), and the samples after
        the event are recomputed with the new contact set. With ``lift_off = "stop"`` the run
        ends at the first lift-off. With ``"continue"`` the arm moves on with the points still
        in contact; the controller keeps bracing a lifted point (so a brief flight ends in a
        touch-down, not in a chatter of switches) until it has risen ``lift_off_gap_m`` above
        its surface, and from then on it is the free arm of Eq. 31 for that point, until it
        touches down again.
        """
        sc, n, p = self.scenario, self.robot.n, self.robot.p
        num = sc.numerics
        n_out = round(sc.duration_s / sc.output_dt_s)
        t_out = np.linspace(0.0, n_out * sc.output_dt_s, n_out + 1)
        nq = 3 * n
        y0 = np.zeros(nq + n + 4)
        y0[:n] = self.q0
        all_points = tuple(range(p)) if self.braced else ()
        # mode = (points in contact, points the controller braces), contact within control
        mode: list[tuple[tuple[int, ...], tuple[int, ...]]] = [(all_points, all_points)]
        fun = [self.rates_function(all_points)]
        events: list[dict[str, Any]] = []
        last_fn: list[np.ndarray] = [np.zeros(0)]

        def set_mode(contact: tuple[int, ...], control: tuple[int, ...]) -> None:
            mode[0] = (contact, control)
            fun[0] = self.rates_function(contact, control)

        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            out = np.empty(y.shape)
            last_fn[0] = fun[0](t, y[:n], y[n:2 * n], y[2 * n:nq], out)[0]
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
        hand_data = self.robot.model.createData()

        def on_sample(k: int, t: float, y: np.ndarray) -> None:
            q, dq, i = y[:n], y[n:2 * n], y[2 * n:nq]
            contact = mode[0][0]
            fn, v = fun[0](t, q, dq, i, scratch)
            model = self.robot.model
            pin.framesForwardKinematics(model, hand_data, q)
            rec["q"][k], rec["dq"][k], rec["i"][k], rec["v"][k] = q, dq, i, v
            if self.braced:
                full = np.zeros(p)
                full[list(contact)] = fn
                rec["fn"][k] = full
            rec["hand"][k] = hand_data.oMf[self.robot.hand_fid].translation
            rec["hand_d"][k] = self.target.position(t)[0]
            rec["constraint"][k] = np.nan
            for j, fid in enumerate(self.robot.brace_fids):
                r = hand_data.oMf[fid].translation
                rec["brace"][k, j] = r
                if j in contact:
                    rec["constraint"][k, j] = self.surfaces[j].residual(r) / np.linalg.norm(
                        self.surfaces[j].n)
            rec["energy_in"][k] = y[nq:nq + n]
            rec["losses"][k] = y[nq + n:]
            reached[0] = k
            if progress is not None:
                progress(t)

        # ---- unilateral contact: event functions, location, re-integration of a step
        def force_at(m: tuple[tuple[int, ...], tuple[int, ...]], t: float, y: np.ndarray
                     ) -> np.ndarray:
            if not m[0]:
                return np.zeros(0)
            return self.rates(m[0], t, y[:n], y[n:2 * n], y[2 * n:nq], scratch, m[1])[0]

        def gap_at(k: int, y: np.ndarray) -> float:
            r = self.robot.frame_position(y[:n], self.robot.brace_fids[k])
            return self.surfaces[k].residual(r) / float(np.linalg.norm(self.surfaces[k].n))

        armed: set[int] = set()   # lifted points that have risen above TOUCH_GAP_M

        def touch_value(k: int, y: np.ndarray) -> float:
            """Touch-down event function [m] of lifted point k: its gap, or, until it has
            risen above TOUCH_GAP_M since its lift-off, the gap + TOUCH_GAP_M (a hysteresis
            that keeps a point leaving at zero gap from touching down at once)."""
            g = gap_at(k, y)
            return g if k in armed else g + TOUCH_GAP_M

        def release_value(k: int, y: np.ndarray) -> float:
            """Release event function [m] of a lifted point the controller still braces."""
            return sc.lift_off_gap_m - gap_at(k, y)

        def event_value(m: tuple[tuple[int, ...], tuple[int, ...]], t: float, y: np.ndarray
                        ) -> float:
            """min over the points of f_n [N] (in contact), of the touch-down function [m]
            (lifted) and of the release function [m] (lifted, still braced by the controller):
            an event happens where it crosses 0 from above."""
            vals = [float(np.min(force_at(m, t, y)))] if m[0] else []
            vals += [touch_value(k, y) for k in range(p) if k not in m[0]]
            vals += [release_value(k, y) for k in m[1] if k not in m[0]]
            return min(vals) if vals else np.inf

        def advance(m: tuple[tuple[int, ...], tuple[int, ...]], ta: float, ya: np.ndarray,
                    tb: float, record: bool) -> np.ndarray:
            """Integrate in mode ``m`` from (ta, ya) to tb; optionally re-record the output
            samples in (ta, tb]."""
            if tb <= ta:
                return ya.copy()
            ks = (list(range(int(np.searchsorted(t_out, ta, side="right")),
                             int(np.searchsorted(t_out, tb, side="right")))) if record else [])
            times = np.array([ta] + [float(t_out[k]) for k in ks] + [tb])
            if len(times) > 2 and times[-2] == tb:
                times = times[:-1]
            end = [ya]
            saved = mode[0]
            set_mode(*m)

            def sample(j: int, t: float, y: np.ndarray) -> None:
                if 1 <= j <= len(ks):
                    on_sample(ks[j - 1], t, y)
                if j == len(times) - 1:
                    end[0] = y.copy()

            try:
                dopri5(rhs, ya, times, rtol=num.rtol, atol=num.atol, max_step=num.max_step_s,
                       on_sample=sample, stats=None)
            finally:
                set_mode(*saved)
            return end[0]

        def locate(m: tuple[tuple[int, ...], tuple[int, ...]], ta: float, ya: np.ndarray,
                   tb: float, gb: float) -> tuple[float, np.ndarray]:
            """Event time in (ta, tb] by the Illinois variant of regula falsi, and the state."""
            ga = event_value(m, ta, ya)
            if not ga > 0.0:
                return ta, ya.copy()
            lo, hi, glo, ghi = ta, tb, ga, gb
            y_hi = None
            side = 0
            for _ in range(60):
                tm = hi - ghi * (hi - lo) / (ghi - glo) if ghi != glo else 0.5 * (lo + hi)
                if not lo < tm < hi:
                    tm = 0.5 * (lo + hi)
                ym = advance(m, ta, ya, tm, record=False)
                gm = event_value(m, tm, ym)
                if gm > 0.0:
                    lo, glo = tm, gm
                    if side == -1:
                        ghi *= 0.5
                    side = -1
                else:
                    hi, ghi, y_hi = tm, gm, ym
                    if side == 1:
                        glo *= 0.5
                    side = 1
                if hi - lo < 1e-9:
                    break
            if y_hi is None:
                y_hi = advance(m, ta, ya, hi, record=False)
            return hi, y_hi

        window: list[Any] = [0.0, y0.copy()]   # start of the last accepted step, its state

        def events_at(m: tuple[tuple[int, ...], tuple[int, ...]], t: float, y: np.ndarray,
                      fn: np.ndarray | None = None, tol_n: float = 0.0, tol_m: float = 0.0
                      ) -> tuple[list[int], list[int], list[int]]:
            """(lift-offs, touch-downs, releases) whose event function is below the tolerance."""
            contact, control = m
            if fn is None:
                fn = force_at(m, t, y)
            up = [contact[j] for j in range(len(contact)) if fn[j] < tol_n]
            down = [k for k in range(p) if k not in contact and touch_value(k, y) < tol_m]
            rel = [k for k in control if k not in contact and k not in down
                   and release_value(k, y) < tol_m]
            return up, down, rel

        def on_step(t: float, y: np.ndarray) -> np.ndarray | None:
            if not self.braced:
                return None
            fn_end = last_fn[0]                   # f_n at (t, y): the step's last stage
            if len(mode[0][0]) == p and fn_end.min() >= 0.0:
                window[0], window[1] = t, y
                return None                       # the usual case: every point stays down
            ta, ya = window
            replaced = None
            for it in range(16):                  # the events inside this step, in turn
                if not any(events_at(mode[0], t, y, None if it else fn_end)):
                    break
                contact, control = mode[0]
                te, ye = locate(mode[0], ta, ya, t, event_value(mode[0], t, y))
                up, down, rel = events_at(mode[0], te, ye, tol_n=1e-9, tol_m=1e-12)
                if not (up or down or rel):       # numerical corner: take the end's events
                    up, down, rel = events_at(mode[0], t, y, None if it else fn_end)
                for k in up:
                    events.append({"t_s": float(te), "type": "lift_off", "brace": int(k)})
                if up and sc.lift_off == "stop":
                    keep = int(np.searchsorted(t_out, te + 1e-12, side="right")) - 1
                    reached[0] = max(0, min(reached[0], keep))
                    raise _LiftOff(f"lift-off: brace {up} force went below 0 N at "
                                   f"t = {te:.6f} s")
                new = tuple(k for k in contact if k not in up)
                armed.difference_update(up)
                if down:
                    armed.difference_update(down)
                    new = tuple(sorted(new + tuple(down)))
                    ye = ye.copy()
                    ye[n:2 * n] = self._impact(ye[:n], ye[n:2 * n], list(new))
                    for k in down:
                        events.append({"t_s": float(te), "type": "touch_down",
                                       "brace": int(k)})
                for k in rel:   # risen lift_off_gap_m: the controller lets the point go
                    events.append({"t_s": float(te), "type": "released", "brace": int(k)})
                new_control = tuple(sorted((set(control) - set(rel)) | set(new)))
                y = advance((new, new_control), te, ye, t, record=True)
                set_mode(new, new_control)
                replaced = y
                ta, ya = te, ye
            # arm the touch-down of points that have risen clear of their surface
            for k in range(p):
                if k not in mode[0][0] and k not in armed and gap_at(k, y) > TOUCH_GAP_M:
                    armed.add(k)
            window[0], window[1] = t, y
            if replaced is not None:
                last_fn[0] = force_at(mode[0], t, y)
            return replaced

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
              i: np.ndarray, out: np.ndarray, control: tuple[int, ...] | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """The closed-loop right-hand side, fused: Pinocchio terms, then one compiled call.

        Fills ``out`` with (dq, ddq, di/dt, v_j i_j, R i^2, (D + D_m) dq^2, friction loss,
        normal-force work) and returns (f_n [N] of the points ``active`` in contact, v [V]).
        Same equations as :meth:`CoupledDynamics.rates` with the controller's voltage, without
        building the intermediate records. ``control`` (default: ``active``) is the set of
        points the controller braces; it may hold points that have just lifted off.
        """
        return self.rates_function(active, control)(t, q, dq, i, out)

    def rates_function(self, active: tuple[int, ...], control: tuple[int, ...] | None = None
                       ) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
        """:meth:`rates` for one set of braces in contact, with every constant bound once."""
        key = (active, active if control is None else control)
        fn = self._rates_cache.get(key)
        if fn is None:
            fn = self._rates_cache[key] = (self._make_rates(active) if key[0] == key[1]
                                           else self._make_mixed_rates(*key))
        return fn

    def _make_mixed_rates(self, active: tuple[int, ...], control: tuple[int, ...]
                          ) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
        """Points in ``control`` but not in ``active`` have lifted off, and the controller
        still braces them (Eq. 25 with their constraint rows) until they rise above
        ``lift_off_gap_m``; the arm moves with the points ``active`` in contact only (Eq. 20-22).
        Used only during such short flights, so it is composed from the readable classes."""
        if not set(active) <= set(control):
            raise InvalidParameter(f"contact set {active} must lie within control set {control}")
        voltage = self.rates_function(control)
        dyn = self.system(active)[0]
        drv = self.drive
        n = self.robot.n
        scratch = np.empty(4 * n + 4)

        def mixed_rates(t: float, q: np.ndarray, dq: np.ndarray, i: np.ndarray,
                        out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            v = voltage(t, q, dq, i, scratch)[1].copy()
            st = dyn.terms(q, dq)
            ddq, fn = dyn.accelerations(st, drv.torque(i))
            out[:n] = dq
            out[n:2 * n] = ddq
            out[2 * n:3 * n] = drv.current_rate(v, i, dq)
            out[3 * n:4 * n] = v * i
            out[4 * n] = np.sum(drv.R * i * i)
            out[4 * n + 1] = np.sum(drv.D_total * dq * dq)
            b = st.brace
            if b is None:
                out[4 * n + 2] = out[4 * n + 3] = 0.0
            else:
                out[4 * n + 2] = float(np.sum(b.K * fn * np.sum(b.slip_dir * b.rdot, axis=1)))
                out[4 * n + 3] = float(np.sum(fn * b.P * b.Cdot))
            return fn, v

        return mixed_rates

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
        control = (ctrl._kp_proj, ctrl._kd_proj, ctrl.brace_targets, ctrl.fn_desired,
                   ctrl.weighted)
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

#: a lifted brace point must rise this far [m] above its surface before a zero gap counts as a
#: touch-down; until then it touches down at this depth (1 nm, far below the 1e-6 m residuals
#: the tests accept)
TOUCH_GAP_M = 1e-9


def simulate(scenario: Scenario, progress: Callable[[float], None] | None = None
             ) -> SimulationResult:
    """Build and run a scenario (see :class:`Simulation`)."""
    return Simulation(scenario).run(progress)
