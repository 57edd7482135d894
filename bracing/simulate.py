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
from bracing.events import TOUCH_GAP_M as TOUCH_GAP_M  # re-exported
from bracing.events import ContactEvents, LiftOffStop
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


class SampleRecorder:
    """The output samples of one run, the arrays of :class:`SimulationResult` (NaN until set).

    Args:
        sim: the simulation (robot, target, brace surfaces).
        t_out: the output times [s].
        progress: called with t [s] after every sample.

    Attributes:
        reached: index of the last output time recorded (the run's end).
    """

    def __init__(self, sim: Simulation, t_out: np.ndarray,
                 progress: Callable[[float], None] | None = None) -> None:
        n, p = sim.robot.n, sim.robot.p
        N = len(t_out)
        self._sim = sim
        self._t_out = t_out
        self._progress = progress
        self._hand_data = sim.robot.model.createData()
        self.columns: dict[str, np.ndarray] = {
            "q": np.full((N, n), np.nan), "dq": np.full((N, n), np.nan),
            "i": np.full((N, n), np.nan), "v": np.full((N, n), np.nan),
            "fn": np.full((N, p if sim.braced else 0), np.nan),
            "hand": np.full((N, 3), np.nan), "hand_d": np.full((N, 3), np.nan),
            "brace": np.full((N, p, 3), np.nan), "constraint": np.full((N, p), np.nan),
            "energy_in": np.full((N, n), np.nan), "losses": np.full((N, 4), np.nan),
        }
        self.reached = 0

    def record(self, k: int, t: float, y: np.ndarray, contact: tuple[int, ...],
               fn: np.ndarray, v: np.ndarray) -> None:
        """Sample k at t [s]: state y, the points ``contact`` in contact with forces fn [N]
        (in that order), voltages v [V]; hand and brace positions [m] from q."""
        sim, rec = self._sim, self.columns
        robot, n = sim.robot, sim.robot.n
        nq = 3 * n
        q, dq, i = y[:n], y[n:2 * n], y[2 * n:nq]
        pin.framesForwardKinematics(robot.model, self._hand_data, q)
        rec["q"][k], rec["dq"][k], rec["i"][k], rec["v"][k] = q, dq, i, v
        if sim.braced:
            full = np.zeros(robot.p)
            full[list(contact)] = fn
            rec["fn"][k] = full
        rec["hand"][k] = self._hand_data.oMf[robot.hand_fid].translation
        rec["hand_d"][k] = sim.target.position(t)[0]
        rec["constraint"][k] = np.nan
        for j, fid in enumerate(robot.brace_fids):
            r = self._hand_data.oMf[fid].translation
            rec["brace"][k, j] = r
            if j in contact:    # C / |n| of Eq. 2 [m]
                rec["constraint"][k, j] = sim.surfaces[j].residual(r) / np.linalg.norm(
                    sim.surfaces[j].n)
        rec["energy_in"][k] = y[nq:nq + n]
        rec["losses"][k] = y[nq + n:]
        self.reached = k
        if self._progress is not None:
            self._progress(t)

    def stop_at(self, t_s: float) -> None:
        """The run ends at t_s [s]: drop the samples after it (a step may have passed it)."""
        keep = int(np.searchsorted(self._t_out, t_s + 1e-12, side="right")) - 1
        self.reached = max(0, min(self.reached, keep))

    def samples(self) -> dict[str, np.ndarray]:
        """t [s] and every column, up to the last sample reached."""
        last = self.reached + 1
        return {"t": self._t_out[:last], **{k: v[:last] for k, v in self.columns.items()}}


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
        touches down again. The event machinery is :class:`bracing.events.ContactEvents`.
        """
        sc, n = self.scenario, self.robot.n
        num = sc.numerics
        n_out = round(sc.duration_s / sc.output_dt_s)
        t_out = np.linspace(0.0, n_out * sc.output_dt_s, n_out + 1)
        y0 = np.zeros(4 * n + 4)                  # (q, dq, i, energy integrals)
        y0[:n] = self.q0
        recorder = SampleRecorder(self, t_out, progress)
        contact = ContactEvents(self, t_out, y0, recorder.record)
        stats = IntegratorStats()
        stop_reason, stop_message = None, ""
        t0 = time.perf_counter()
        try:
            dopri5(contact.rhs, y0, t_out, rtol=num.rtol, atol=num.atol,
                   max_step=num.max_step_s, on_sample=contact.on_sample,
                   on_step=contact.on_step if self.braced else None, stats=stats)
        except PainleveStop as exc:
            stop_reason, stop_message = "painleve", str(exc)
        except LiftOffStop as exc:
            recorder.stop_at(exc.t_s)
            stop_reason, stop_message = "lift_off", str(exc)
        except (StepCollapse, FloatingPointError, np.linalg.LinAlgError) as exc:
            stop_reason, stop_message = "diverged", f"diverged: {exc}"
        wall = time.perf_counter() - t0
        if stop_reason is not None:
            stop_message += f" (stopped at t = {t_out[recorder.reached]:.2f} s)"
        return SimulationResult(
            scenario=sc, **recorder.samples(), stop_reason=stop_reason,
            stop_message=stop_message, events=contact.events, stats=stats, wall_time_s=wall,
            hand_axes=self.hand_axes)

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


_NO_FORCE = np.zeros(0)


def simulate(scenario: Scenario, progress: Callable[[float], None] | None = None
             ) -> SimulationResult:
    """Build and run a scenario (see :class:`Simulation`)."""
    return Simulation(scenario).run(progress)
