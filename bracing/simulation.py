"""A scenario made concrete and run: :class:`Simulation` (robot, drives, task, initial pose,
the checks a run needs) builds the :class:`bracing.problem.Problem` of the run, an engine solves
it (:mod:`bracing.engines`), and the samples become a :class:`bracing.result.SimulationResult`
with the limit checks of :mod:`bracing.limits`.

The state integrated is (q, dq, i) plus running integrals of the power terms: electrical input
v_j i_j per joint (Eq. 29), resistive loss R i^2, viscous loss (D + D_m) dq^2, sliding-friction
loss and the work of the normal force (non-zero only through the constraint stabilisation). They
make the energies of Eq. 29-30, 34-35 exact integrals along the solution and let the tests close
the power balance.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from bracing import engines, limits
from bracing.constraint import BraceConstraint
from bracing.dynamics import CoupledDynamics
from bracing.errors import InvalidFrame, ScenarioError, SingularBrace, UnreachableError
from bracing.ik import IKTarget, chain_reach, solve_initial_pose
from bracing.integrate import IntegratorStats
from bracing.model import LWA, BracePointSpec, RobotModel
from bracing.motor import DriveParameters
from bracing.problem import Problem, Samples
from bracing.result import SimulationResult
from bracing.scenario import SCENARIO_DIR, Scenario
from bracing.task import Geometry, Task


class Simulation:
    """A scenario made concrete: robot, drives, task and initial state, checked at the door.

    Args:
        scenario: the validated scenario.
        robot: an already loaded robot to reuse (same robot, hand and brace points).

    Raises:
        BracingError: with a one-line message naming the field, when the scenario cannot run
            (an unknown frame, a brace surface no point can touch, the circle out of reach, no
            initial pose, a singular brace, ...).
    """

    def __init__(self, scenario: Scenario, robot: RobotModel | None = None) -> None:
        self.scenario = sc = scenario
        self.robot = robot if robot is not None else self._load_robot(sc)
        robot = self.robot
        n = robot.n
        engines.check_joint_count(n, f"'{robot.source.name}'")   # before any work on it
        _check_joint_lists(sc, robot)
        self.drive = DriveParameters.from_paper(n, **{k: getattr(sc.motor, k) for k in (
            "D", "Kt", "R", "L", "Im", "k", "dm", "Km", "Jm", "Dm", "Kv")})
        robot.model.armature = self.drive.Jm.copy()     # crba gives M + J_m (Eq. 20)
        if sc.mode == "braced" and robot.p == 0:
            raise ScenarioError("mode: 'braced' needs at least one entry in braces")
        self.braced = sc.mode == "braced" and robot.p > 0
        self.task = Task.build(sc, robot)
        self.geometry = Geometry(robot, self.task.plane)
        self.full_constraint = BraceConstraint(
            robot.brace_fids, list(self.task.surfaces[:robot.p]),
            [b.friction_K for b in sc.braces[:robot.p]], sc.numerics.slip_width_mps)
        self.voltage_limit = self._voltage_limit()
        self._check_online()
        self.q0 = self.initial_pose()
        self.check_reach()
        robot.set_payload_mass(sc.payload_schedule[0][1] if sc.payload_schedule
                               else sc.payload_kg)

    @staticmethod
    def _load_robot(sc: Scenario) -> RobotModel:
        specs = [BracePointSpec(frame=b.frame, link=b.link, point_m=tuple(b.point_m))  # type: ignore[arg-type]
                 for b in sc.braces]
        kwargs: dict[str, Any] = dict(payload_frame=sc.payload_frame or None,
                                      locked_joints=sc.locked_joints,
                                      hand_point_m=sc.hand.point_m)
        try:
            return RobotModel(sc.robot, sc.hand_frame, specs, **kwargs)
        except InvalidFrame as exc:
            # a free run does not need its brace points: without them, it still runs
            if sc.mode != "free" or not str(exc).startswith("braces["):
                raise
            return RobotModel(sc.robot, sc.hand_frame, (), **kwargs)

    # ---------------------------------------------------------------------------- checks
    @property
    def plane_rows(self) -> tuple[int, int] | None:
        """World rows of the arm's plane when it is spanned by two world axes, else None."""
        plane = self.task.plane
        return None if plane is None else plane.world_rows

    @property
    def hand_axes(self) -> tuple[int, ...]:
        return self.task.hand_axes

    @property
    def target(self) -> Any:
        """The hand target circle (Eq. 26-27)."""
        return self.task.circle

    @property
    def surfaces(self) -> tuple[Any, ...]:
        return self.task.surfaces

    def _voltage_limit(self) -> np.ndarray:
        n, given = self.robot.n, self.scenario.motor.voltage_limit_V
        if given is None:
            return np.full(n, np.inf)
        arr = np.asarray(given, dtype=float)
        arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
        if arr.shape != (n,) or not np.all(arr > 0):
            raise ScenarioError(f"motor.voltage_limit_V: need a number or {n} numbers > 0 V, "
                                f"got {given}")
        return arr

    def _current_gain(self) -> np.ndarray:
        n, given = self.robot.n, self.scenario.motor.current_loop_gain_V_per_A
        arr = np.asarray(given, dtype=float)
        arr = np.full(n, float(arr)) if arr.ndim == 0 else arr
        if arr.shape != (n,) or not np.all(arr >= 0):
            raise ScenarioError(f"motor.current_loop_gain_V_per_A: need a number or {n} numbers "
                                f">= 0 V/A, got {given}")
        return arr

    def _check_online(self) -> None:
        for k, b in enumerate(self.scenario.braces[:self.robot.p]):
            if b.placement == "online" and not (b.map or b.online_targets):
                raise ScenarioError(f"braces[{k}].placement: 'online' needs braces[{k}].map "
                                    f"(an optimal-brace map file) or braces[{k}].online_targets")

    def check_surfaces(self) -> None:
        """Refuse brace surfaces that a brace point can never lie on (or never move along).

        A planar arm moves its points in its plane only, so a normal perpendicular to that
        plane leaves C(q) of Eq. 2 constant (dC/dq = 0). And a plane farther from the first
        joint than the links up to the brace point reach cannot be touched at all.
        """
        robot, plane = self.robot, self.task.plane
        pin.forwardKinematics(robot.model, robot.data, pin.neutral(robot.model))
        origin = robot.data.oMi[1].translation.copy()
        for k, fid in enumerate(robot.brace_fids):
            surf = self.task.surfaces[k]
            label = robot.brace_specs[k].label
            if plane is not None and abs(abs(float(surf.unit_normal @ plane.axis)) - 1) < 1e-9:
                h, w = plane.axis_names
                raise SingularBrace(
                    f"braces[{k}].normal: {list(surf.normal)} is perpendicular to the arm's "
                    f"{h}-{w} plane of motion; no joint moves brace point '{label}' along it")
            dist = abs(surf.residual(origin)) / float(np.linalg.norm(surf.n))
            reach = chain_reach(robot, None, fid)
            if dist > reach + 1e-9:
                raise UnreachableError(
                    f"braces[{k}]: brace point '{label}' cannot be on its surface n·r = d: the "
                    f"plane is {dist:.3f} m from the first joint, the point reaches "
                    f"{reach:.3f} m at most")

    def check_reach(self) -> None:
        """Refuse a target circle whose far side the hand cannot reach: from the last brace
        point on the hand's chain (at its target), or from the first joint of a free arm."""
        robot, circle = self.robot, self.task.circle
        model = robot.model
        start_fid, start = None, None
        if self.braced:
            hand_chain = set(_ancestors(model, model.frames[robot.hand_fid].parentJoint))
            best = -1
            for k, fid in enumerate(robot.brace_fids):
                j = model.frames[fid].parentJoint
                target = self.task.brace_targets[k]
                if j in hand_chain and j > best and np.all(np.isfinite(target)):
                    best, start_fid, start = j, fid, target
        if start is None:
            data = model.createData()
            pin.forwardKinematics(model, data, pin.neutral(model))
            start = data.oMi[1].translation.copy()
            where = "the first joint"
        else:
            assert start_fid is not None
            label = robot.brace_specs[robot.brace_fids.index(start_fid)].label
            where = f"brace point '{label}' at {self.geometry.shown(start)}"
        reach = chain_reach(robot, start_fid, robot.hand_fid)
        far = float(np.max(np.linalg.norm(circle.points() - start, axis=1)))
        if far > reach + 1e-9:
            raise UnreachableError(
                f"target: the circle (radius {circle.radius_m:g} m) is out of reach: its far "
                f"side is {far:.3f} m from {where}, the links to the hand reach {reach:.3f} m")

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
        return None if robot.reference_q is None else robot.theta_of(robot.reference_q)

    def initial_pose(self) -> np.ndarray:
        """theta(0) [rad]: ``initial_q_rad``, or inverse kinematics from the initial brace points
        and hand position (docs/assumptions.md, decision 7)."""
        sc, robot = self.scenario, self.robot
        if self.braced:
            self.check_surfaces()
        if sc.initial_q_rad:
            q0 = np.asarray(sc.initial_q_rad, dtype=float)
            if q0.shape != (robot.n,):
                raise ScenarioError(f"initial_q_rad: need {robot.n} angles, got {len(q0)}")
            j = robot.first_outside_limits(q0)
            if j is not None:
                lo, hi = robot.position_limits()
                raise ScenarioError(
                    f"initial_q_rad[{j}]: {q0[j]:.4g} rad is outside the limits "
                    f"[{lo[j]:.4g}, {hi[j]:.4g}] of joint '{robot.joint_names[j]}'")
        else:
            q0 = self._solve_pose()
        if self.braced:
            self._check_initial_brace(q0)
        return q0

    def _solve_pose(self) -> np.ndarray:
        sc, robot, geo, plane = self.scenario, self.robot, self.geometry, self.task.plane
        targets = []
        for k, (b, fid) in enumerate(zip(sc.braces, robot.brace_fids, strict=False)):
            if b.initial_m is None:
                if self.braced:
                    raise ScenarioError(f"braces[{k}].initial_m: needed to place the arm")
                continue
            pos = geo.world_point(b.initial_m, f"braces[{k}].initial_m", fid)
            if self.braced:
                surf = self.task.surfaces[k]
                off = surf.residual(pos) / np.linalg.norm(surf.n)
                if abs(off) > 1e-9:
                    raise UnreachableError(
                        f"braces[{k}].initial_m: {list(b.initial_m)} is {off:+.4g} m off its "
                        "surface n·r = d; a brace starts on it")
            targets.append(IKTarget(f"braces[{k}].initial_m", fid, pos, list(b.initial_m)))
        hand0 = geo.world_point(sc.hand.initial_m, "hand.initial_m", robot.hand_fid)
        hand = IKTarget("hand.initial_m", robot.hand_fid, hand0, list(sc.hand.initial_m))
        basis = None if plane is None else np.stack([plane.u, plane.v])
        try:
            return solve_initial_pose(robot, [*targets, hand], basis, sc.ik_branch,
                                      seed=self.ik_seed())
        except UnreachableError:
            if self.braced or not targets:
                raise
            # a free run does not need its brace points where the scenario puts them
            return solve_initial_pose(robot, [hand], basis, sc.ik_branch, seed=self.ik_seed())

    def _check_initial_brace(self, q0: np.ndarray) -> None:
        robot = self.robot
        q = robot.q_of(q0)
        pin.computeJointJacobians(robot.model, robot.data, q)
        pin.updateFramePlacements(robot.model, robot.data)
        rows = []
        for k, fid in enumerate(robot.brace_fids):
            surf = self.task.surfaces[k]
            off = surf.residual(robot.data.oMf[fid].translation) / np.linalg.norm(surf.n)
            if abs(off) > 1e-6:
                raise UnreachableError(
                    f"braces[{k}]: the brace point is {off:+.4g} m off its surface at t = 0")
            Cq = surf.unit_normal @ pin.getFrameJacobian(robot.model, robot.data, fid, LWA)[:3]
            if np.linalg.norm(Cq) < 1e-9:
                raise SingularBrace(
                    f"braces[{k}]: at the initial pose no joint moves brace point "
                    f"'{robot.brace_specs[k].label}' along its surface normal")
            rows.append(Cq)
        if robot.p > 1 and np.linalg.matrix_rank(np.array(rows), tol=1e-9) < robot.p:
            raise SingularBrace(
                "braces: at the initial pose the brace constraints are dependent "
                "(dC/dq has rank < p); their forces cannot be set one by one")

    # ------------------------------------------------------------------------- problem
    def problem(self) -> Problem:
        """The numeric problem of this run (see :mod:`bracing.problem`)."""
        sc, robot, drv, task = self.scenario, self.robot, self.drive, self.task
        n, p = robot.n, robot.p
        model = robot.model.copy()
        model.armature = drv.Jm.copy()
        model.inertias[robot._payload_joint] = robot._base_inertia   # the arm without payload
        if sc.payload_schedule:
            times = np.array([float(a) for a, _ in sc.payload_schedule])
            masses = np.array([float(m) for _, m in sc.payload_schedule])
        else:
            times, masses = np.array([0.0]), np.array([float(sc.payload_kg)])
        est = sc.estimator
        circle = task.circle
        num = sc.numerics
        n_out = round(sc.duration_s / sc.output_dt_s)
        payload_grid, table = self._placement_tables()
        return Problem(
            model=model, n=n, joint_q_index=robot.q_index.astype(np.int64),
            joint_unbounded=robot.unbounded, hand_fid=int(robot.hand_fid),
            brace_fids=np.array(robot.brace_fids, dtype=np.int64),
            payload_fid=int(robot.payload_fid),
            payload_schedule_t_s=times, payload_schedule_kg=masses,
            D=drv.D_total.copy(), Km=drv.Km.copy(), R=drv.R.copy(), L=drv.L.copy(),
            Kv=drv.Kv.copy(),
            normals=self.full_constraint.normals.copy(),
            offsets=self.full_constraint.offsets.copy(),
            friction_K=self.full_constraint.K.copy(), slip_width_mps=float(num.slip_width_mps),
            baumgarte_alpha=float(num.baumgarte_alpha),
            baumgarte_beta=float(num.baumgarte_beta), painleve_ratio=float(num.painleve_ratio),
            circle_center_m=circle.center.copy(), circle_u_m=circle.rho_u.copy(),
            circle_v_m=circle.rho_v.copy(), circle_omega=float(circle.omega),
            hand_Kp=task.hand_Kp.copy(), hand_Kd=task.hand_Kd.copy(),
            brace_Kp=task.brace_Kp[:p].copy(), brace_Kd=task.brace_Kd[:p].copy(),
            brace_target_m=task.brace_targets[:p].copy(),
            fn_desired_N=task.fn_desired[:p].copy(),
            weighted_inverse=sc.pseudo_inverse == "inertia_weighted", braced=self.braced,
            free_gravity_compensation=sc.free_controller == "gravity_compensated",
            saturate=sc.limits == "saturate", effort_limit_Nm=robot.effort_limits(),
            current_loop_gain_V_per_A=self._current_gain(),
            voltage_limit_V=self.voltage_limit.copy(),
            lift_off_continue=sc.lift_off == "continue", lift_off_gap_m=float(sc.lift_off_gap_m),
            estimator=bool(est.enabled), observer_gain_per_s=float(est.observer_gain_per_s),
            estimate_time_constant_s=float(est.time_constant_s),
            estimate_initial_kg=float(masses[0] if est.initial_kg is None else est.initial_kg),
            estimate_max_kg=float(est.max_kg),
            online=np.array([b.placement == "online" for b in sc.braces[:p]], dtype=bool),
            placement_payload_kg=payload_grid, placement_target_m=table,
            placement_time_constant_s=float(sc.placement.time_constant_s),
            placement_speed_mps=float(sc.placement.speed_mps),
            rtol=float(num.rtol), atol=float(num.atol), max_step_s=float(num.max_step_s),
            t_out=np.linspace(0.0, n_out * sc.output_dt_s, n_out + 1),
            theta0=np.asarray(self.q0, dtype=float).copy())

    def _placement_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """(payload grid (m,) [kg], brace targets (p, m, 3) [m]) of the online braces; fixed
        braces hold their target on every row."""
        sc, robot, task = self.scenario, self.robot, self.task
        p = robot.p
        per_brace: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for k, b in enumerate(sc.braces[:p]):
            if b.placement != "online":
                continue
            per_brace[k] = self._online_map(k)
        grid = (np.unique(np.concatenate([m for m, _ in per_brace.values()])) if per_brace
                else np.array([0.0]))
        table = np.repeat(task.brace_targets[:p, None, :], len(grid), axis=1)
        for k, (m, targets) in per_brace.items():
            for c in range(3):
                table[k, :, c] = np.interp(grid, m, targets[:, c])
        return grid, table

    def _online_map(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """T_k(m) of online brace k: (payloads (m,) [kg], world targets (m, 3) [m])."""
        sc, geo = self.scenario, self.geometry
        b, fid = sc.braces[k], self.robot.brace_fids[k]
        if b.map:
            payloads, points = self._targets_from_map(k, self._resolve(b.map, k))
        else:
            rows = [list(r) for r in b.online_targets]
            if any(len(r) not in (3, 4) for r in rows):
                raise ScenarioError(f"braces[{k}].online_targets: rows are [payload_kg, h, w] "
                                    "(planar) or [payload_kg, x, y, z]")
            payloads = np.array([r[0] for r in rows], dtype=float)
            points = np.array([geo.world_point(r[1:], f"braces[{k}].online_targets", fid)
                               for r in rows])
        order = np.argsort(payloads)
        payloads, points = payloads[order], points[order]
        if np.any(np.diff(payloads) <= 0):
            raise ScenarioError(f"braces[{k}].online_targets: payloads must differ")
        surf = self.task.surfaces[k]
        off = np.abs(points @ surf.n - surf.offset_m) / np.linalg.norm(surf.n)
        if np.any(off > 1e-6):
            raise ScenarioError(f"braces[{k}]: an online brace target is {off.max():.3g} m off "
                                "its surface")
        return payloads, points

    def _targets_from_map(self, k: int, path: Path) -> tuple[np.ndarray, np.ndarray]:
        """Brace k's targets per payload from an optimal-brace map (``bracing brace-map``): the
        map's y_d2 for this run's circle centre, on the brace's surface at its target's height."""
        from bracing.errors import BracingError
        from bracing.optimize.brace_map import BraceMap

        plane = self.task.plane
        if plane is None:
            raise ScenarioError(f"braces[{k}].map: an optimal-brace map holds y_d2 along the "
                                "floor of a planar arm; give online_targets for a spatial arm")
        bmap = BraceMap.load(path)
        center_h = float(plane.to_plane(self.task.circle.center)[0])
        height = float(plane.to_plane(self.task.brace_targets[k])[1])
        fid = self.robot.brace_fids[k]
        payloads = np.asarray(bmap.payloads_kg, dtype=float)
        try:
            yd2 = [bmap.target(center_h, float(m)) for m in payloads]
        except BracingError as exc:
            raise ScenarioError(f"braces[{k}].map: {exc}") from None
        points = np.array([self.geometry.world_point([y, height], f"braces[{k}].map", fid)
                           for y in yd2])
        return payloads, points

    def _resolve(self, path: str, k: int) -> Path:
        p = Path(path).expanduser()
        for cand in (p, SCENARIO_DIR / p, SCENARIO_DIR.parent / p):
            if cand.is_file():
                return cand
        raise ScenarioError(f"braces[{k}].map: no file '{path}' (relative to the working "
                            "folder, scenarios/ or the project)")

    # ------------------------------------------------------------------------------- run
    def run(self, progress: Callable[[float], None] | None = None,
            engine: str | None = None) -> SimulationResult:
        """Integrate from 0 to ``duration_s`` with ``engine`` (``native`` or ``python``, see
        :mod:`bracing.engines`); ``progress(t)`` may be called as it goes.

        The contact is unilateral: a brace point whose force f_n would fall below 0 N lifts off,
        a lifted point touches down with a plastic impact (the rules and the event location are
        in :mod:`bracing.problem`). Joint and actuator limits are checked on the samples
        (:mod:`bracing.limits`).
        """
        samples = engines.run(self.problem(), engine, progress)
        return self._result(samples)

    def _result(self, s: Samples) -> SimulationResult:
        sc, robot = self.scenario, self.robot
        lim = limits.JointLimits(tuple(robot.joint_names), *robot.position_limits(),
                                 robot.velocity_limits(), robot.effort_limits(),
                                 self.voltage_limit)
        torque = s.i * self.drive.Km[None, :]
        breaches = limits.breaches(s.t, s.theta, s.dtheta, torque, s.v, lim)
        stop_reason, stop_message, last = s.stop_reason, s.stop_message, len(s.t)
        if sc.limits == "stop" and breaches:
            first = breaches[0]
            engine_end = float(s.t[-1]) if s.stop_reason else np.inf
            if first["t_s"] <= engine_end:
                last = int(np.searchsorted(s.t, first["t_s"] + 1e-12, side="right"))
                last = max(1, last)
                stop_reason = first["type"]
                stop_message = (f"{limits.message(first)} (stopped at t = "
                                f"{s.t[last - 1]:.2f} s)")
                breaches = breaches[:1]
        cut = slice(0, last)
        contact = (s.events if last == len(s.t) else
                   [e for e in s.events if e["t_s"] <= s.t[last - 1] + 1e-9])
        events = sorted(contact + breaches, key=lambda e: e["t_s"])
        return SimulationResult(
            scenario=sc, t=s.t[cut], q=s.theta[cut], dq=s.dtheta[cut], i=s.i[cut], v=s.v[cut],
            fn=s.fn[cut], hand=s.hand[cut], hand_d=s.hand_d[cut], brace=s.brace[cut],
            constraint=s.constraint[cut], energy_in=s.energy_in[cut], losses=s.losses[cut],
            payload_kg=s.payload_kg[cut], payload_est_kg=s.payload_est_kg[cut],
            brace_target=s.brace_target[cut], stop_reason=stop_reason,
            stop_message=stop_message, events=events,
            stats=IntegratorStats(s.steps, s.rejected, s.evaluations, s.jacobians),
            wall_time_s=s.wall_time_s, engine=s.engine, hand_axes=self.task.hand_axes,
            hand_projection=self.task.hand_projection.copy(),
            joint_names=list(robot.joint_names),
            limits={"policy": sc.limits, "joints": limits.peaks(
                s.theta[cut], s.dtheta[cut], torque[cut], s.v[cut], lim)})

    # --------------------------------------------------------------- readable model API
    def dynamics(self, points: tuple[int, ...]) -> CoupledDynamics:
        """Eq. 20-22 on this robot (its current payload) with the brace points ``points``."""
        num = self.scenario.numerics
        cons = self.full_constraint.subset(list(points)) if points else None
        return CoupledDynamics(self.robot, self.drive, cons, num.baumgarte_alpha,
                               num.baumgarte_beta, num.painleve_ratio)

    def terms_at(self, q: np.ndarray, dq: np.ndarray) -> Any:
        """Model terms at joint angles q [rad] and rates dq [rad/s], with every brace point in
        contact when braced."""
        points = tuple(range(self.robot.p)) if self.braced else ()
        return self.dynamics(points).terms(self.robot.q_of(q), dq)

    def closed_loop(self) -> Any:
        """The Python engine's closed loop of this run (for tests and notebooks)."""
        from bracing.engines.python import ClosedLoop

        return ClosedLoop(self.problem())

    def with_scenario(self, **changes: Any) -> Simulation:
        """A simulation of this scenario with some fields replaced, reusing the robot when the
        robot fields are unchanged."""
        sc = dataclasses.replace(self.scenario, **changes)
        return Simulation(sc)


_ROBOTS: dict[tuple[Any, ...], RobotModel] = {}


def cached_robot(scenario: Scenario) -> RobotModel:
    """The robot of ``scenario``, loaded once per process for the same robot fields (URDF, hand,
    brace points, payload frame, locked joints): sweeps and optimisations build many
    simulations of one arm. Only for simulations built and run one after the other (each sets
    the robot's payload and armature)."""
    key = (scenario.robot, scenario.hand_frame, tuple(scenario.hand.point_m),
           scenario.payload_frame, tuple(scenario.locked_joints), scenario.mode,
           tuple((b.frame, b.link, tuple(b.point_m)) for b in scenario.braces))
    if key not in _ROBOTS:
        if len(_ROBOTS) >= 16:
            _ROBOTS.pop(next(iter(_ROBOTS)))
        _ROBOTS[key] = Simulation._load_robot(scenario)
    return _ROBOTS[key]


def _ancestors(model: pin.Model, joint: int) -> list[int]:
    out = []
    while joint > 0:
        out.append(int(joint))
        joint = model.parents[joint]
    return out


def simulate(scenario: Scenario, progress: Callable[[float], None] | None = None,
             engine: str | None = None) -> SimulationResult:
    """Build and run a scenario (see :class:`Simulation`): ``bracing.simulate(sc)``.

    Args:
        scenario: the scenario (``bracing.load_scenario``).
        progress: called with the simulated time t [s] as the run goes, or None.
        engine: ``native`` (the C++ core, the default) or ``python`` (the reference).
    """
    return Simulation(scenario).run(progress, engine)


def _check_joint_lists(sc: Scenario, robot: RobotModel) -> None:
    """Every per-joint list of the scenario has one value per joint of the robot; else one error
    that names them all (a scenario written for another arm, run with ``--robot``)."""
    fields = [(f"motor.{f.name}", getattr(sc.motor, f.name)) for f in dataclasses.fields(sc.motor)]
    fields += [("ik_seed_q_rad", sc.ik_seed_q_rad), ("initial_q_rad", sc.initial_q_rad)]
    wrong = [(name, v) for name, v in fields
             if isinstance(v, (tuple, list)) and len(v) not in (0, robot.n)]
    if not wrong or (len(wrong) == 1 and wrong[0][0].endswith("q_rad")):
        return   # none, or one list of angles: its own check says "need n angles"
    names = ", ".join(name for name, _ in wrong)
    sizes = sorted({len(v) for _, v in wrong})
    first, values = wrong[0]
    example = "[]" if first.endswith("q_rad") else f"{float(values[0]):g}"
    raise ScenarioError(
        f"{names}: {' or '.join(map(str, sizes))} values each, but robot "
        f"'{robot.source.name}' has {robot.n} joints; give {robot.n} values, one number for a "
        f"motor field (every joint the same) or [] for the angles (the IK decides), e.g. --set "
        f"{first}={example}")
