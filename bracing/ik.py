"""Initial pose from the initial brace points and hand position (inverse kinematics within joint
limits).

Many configurations reach the same points on a redundant arm. For arms that move in a plane the
pose is chosen by a branch rule per segment of the chain between consecutive targets (base ->
brace 1 -> ... -> hand): every joint inside a segment lies on the ``up`` side of the segment's
chord (counter-clockwise of it in the plane's (h, w) coordinates, the y-z plane for the paper's
arm) or on the ``down`` side. For the paper's arm, ``up`` puts link 1 above the floor and joint 4
above the line from the elbow to the hand. Spatial arms take the solution nearest the seed
configuration.

The unknowns are the joint angles theta (one per degree of freedom; a continuous joint's angle,
not its cos/sin coordinates). Each attempt is a bounded damped least-squares solve (projected
Levenberg-Marquardt: every iterate is clipped into the joint limits), started from the seed and
then from deterministic random configurations within the limits.

The work of one solve is bounded (:data:`IK_WORK_BUDGET`): every Levenberg-Marquardt iteration
(a Jacobian, a factorisation, its step trials) costs n^2 units on an n-joint arm, so an arm of up
to 7 joints never meets the bound (64 starts, then the search for the failing target, take at
most 25 600 iterations with 4 targets) while a long chain gives up within seconds, in one line
that says what was tried and how to give ``initial_q_rad`` instead.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from bracing.errors import IKBudgetExceeded, UnreachableError
from bracing.model import LWA, RobotModel


@dataclass(frozen=True)
class IKTarget:
    """A point of the robot (frame id) that must sit at a world position.

    Attributes:
        name: field that asked for it (for messages), e.g. ``hand.initial_m``.
        fid: frame id.
        position: world position (3,) [m].
        shown: the position as the scenario wrote it (2-D for a planar arm), for messages.
    """

    name: str
    fid: int
    position: np.ndarray
    shown: list[float] | None = None

    @property
    def where(self) -> list[float]:
        return self.shown if self.shown is not None else np.round(self.position, 4).tolist()


#: the work one initial-pose solve may do, in n^2-weighted Levenberg-Marquardt iterations
#: (n joints): the whole search of an arm of up to 7 joints and 4 targets (at most
#: (64 + 16 * 4) * 200 = 25 600 iterations, 1.25e6 units); 366 iterations on a 64-joint chain
#: (0.2-0.5 s), 37 on a 200-joint one (a few seconds)
IK_WORK_BUDGET = 1_500_000


class _OutOfBudget(Exception):
    """Raised inside the search when :class:`WorkBudget` is used up."""


class WorkBudget:
    """The work bound of one initial-pose solve (see :data:`IK_WORK_BUDGET`).

    Args:
        n: joints of the arm [-]; an iteration costs n^2 units.
        units: the budget [n^2-weighted iterations].
    """

    def __init__(self, n: int, units: float = IK_WORK_BUDGET) -> None:
        if n < 1 or not units > 0:
            raise ValueError(f"WorkBudget: need n >= 1 and units > 0, got {n}, {units}")
        self.cost = float(n) ** 2
        self.units = float(units)
        self.iterations = 0   #: Levenberg-Marquardt iterations done
        self.starts = 0       #: starting configurations tried

    def iterate(self) -> None:
        """Account for one iteration; raises :class:`_OutOfBudget` past the bound."""
        if (self.iterations + 1) * self.cost > self.units:
            raise _OutOfBudget
        self.iterations += 1


def _chain_joints(model: pin.Model, fid: int) -> list[int]:
    """Joint ids from the root to the frame's parent joint."""
    j = model.frames[fid].parentJoint
    chain = []
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    return chain[::-1]


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _solve_from(robot: RobotModel, targets: Sequence[IKTarget], basis: np.ndarray,
                theta0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                budget: WorkBudget | None = None) -> tuple[np.ndarray, float]:
    """One bounded least-squares solve from theta0; (theta, largest position error [m])."""
    model, data = robot.model, robot.data   # a Data costs O(n^3) to make (1.2 s at n = 200)
    if budget is not None:
        budget.starts += 1

    def residual(theta: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, robot.q_of(theta))
        return np.concatenate([basis @ (data.oMf[t.fid].translation - t.position)
                               for t in targets])

    def jac(theta: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(model, data, robot.q_of(theta))
        pin.updateFramePlacements(model, data)
        return np.vstack([basis @ pin.getFrameJacobian(model, data, t.fid, LWA)[:3]
                          for t in targets])

    return _levenberg_marquardt(residual, jac, theta0, lo, hi, budget=budget)


def _levenberg_marquardt(residual: Any, jac: Any, x0: np.ndarray, lo: np.ndarray,
                         hi: np.ndarray, max_iter: int = 200,
                         budget: WorkBudget | None = None) -> tuple[np.ndarray, float]:
    """Projected Levenberg-Marquardt with Marquardt's scaling: min |residual(x)|^2 with every
    iterate clipped into [lo, hi]. Returns (x, the largest |residual| component [m])."""
    x = np.clip(x0, lo, hi)
    r = residual(x)
    cost = float(r @ r)
    damping = 1e-3
    for _ in range(max_iter):
        if cost < 1e-30 or float(np.abs(r).max()) < 1e-13:   # far below any tolerance [m]
            break
        if budget is not None:
            budget.iterate()
        J = jac(x)
        H, g = J.T @ J, J.T @ r
        scale = np.diag(H) + 1e-12
        while True:
            step = np.linalg.solve(H + damping * np.diag(scale), -g)
            x_new = np.clip(x + step, lo, hi)
            r_new = residual(x_new)
            cost_new = float(r_new @ r_new)
            if cost_new < cost:
                moved = float(np.max(np.abs(x_new - x)))
                x, r, cost = x_new, r_new, cost_new
                damping = max(damping / 3.0, 1e-12)
                break
            damping *= 4.0
            if damping > 1e12:
                return x, float(np.abs(r).max())
        if moved < 1e-15:
            break
    return x, float(np.abs(r).max())


def chain_reach(robot: RobotModel, fid_from: int | None, fid_to: int) -> float:
    """Largest distance [m] the links between two frames of a serial chain can span: the summed
    distances between the joint origins in between at q = 0 (``fid_from`` None: from the first
    joint's origin at q = 0), plus the travel of each prismatic joint that moves the end
    against the start, max(|lower|, |upper|) of its limits [m] (inf without limits).

    Each slide adds a displacement s a (|s| within that travel) to the fixed offsets between
    the joint origins, so by the triangle inequality no pose spans more; a chain stretched
    straight with every slide at its longest end spans exactly this."""
    model, data = robot.model, robot.data   # a Data costs O(n^3) to make (1.2 s at n = 200)
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    if fid_from is None:   # the start, joint 1's origin at q = 0, moves with a slide at joint 1
        start, first, moving = data.oMi[1].translation.copy(), 1, 1
    else:
        start, first = data.oMf[fid_from].translation.copy(), model.frames[fid_from].parentJoint
        moving = first + 1
    chain = _chain_joints(model, fid_to)
    pts = [start] + [data.oMi[j].translation for j in chain if j > first]
    pts.append(data.oMf[fid_to].translation)
    lo, hi = robot.position_limits()
    travel = sum(max(abs(float(lo[j - 1])), abs(float(hi[j - 1]))) for j in chain
                 if j >= moving and robot.joint_kinds[j - 1] == "prismatic")
    return float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(pts))) + travel


def _reach_check(robot: RobotModel, targets: Sequence[IKTarget]) -> None:
    """Necessary condition: each target is within the summed link lengths of its segment."""
    model = robot.model
    prev_fid: int | None = None
    prev_pos: np.ndarray | None = None
    prev_name = "the first joint"
    for t in sorted(targets, key=lambda t: len(_chain_joints(model, t.fid))):
        reach = chain_reach(robot, prev_fid, t.fid)
        if prev_pos is None:
            data = robot.data
            pin.forwardKinematics(model, data, pin.neutral(model))
            prev_pos = data.oMi[1].translation.copy()
        dist = float(np.linalg.norm(t.position - prev_pos))
        if dist > reach + 1e-9:
            raise UnreachableError(
                f"{t.name}: {t.where} is out of reach: {dist:.3f} m from {prev_name} (the "
                f"point before it on the chain), the links between reach {reach:.3f} m")
        prev_fid, prev_pos, prev_name = t.fid, t.position, t.name


def _angle(d: np.ndarray) -> float:
    return float(np.arctan2(d[1], d[0]))


def _branch(robot: RobotModel, targets: Sequence[IKTarget], theta: np.ndarray, side: str,
            basis: np.ndarray) -> tuple[bool, np.ndarray]:
    """(whether the pose is on the ``side`` branch, the pose's mirror image): every segment of
    the chain (base -> target 1 -> ...) with a joint off the side of its chord reflected across
    its chord. The reflection keeps the segment's ends, so it places the targets as the pose
    does, on the other branch. Each joint turns by s (D_after - D_before), D = 2 (psi - phi) the
    turn of a link of a reflected segment (phi its direction, psi the chord's; 0 for the
    others), s the sign of the joint axis along the plane normal."""
    model, data = robot.model, robot.data   # a Data costs O(n^3) to make (1.2 s at n = 200)
    q = robot.q_of(theta)
    pin.framesForwardKinematics(model, data, q)
    jac = pin.computeJointJacobians(model, data, q)
    normal = np.cross(basis[0], basis[1])
    start = data.oMi[1].translation.copy()
    done = 0   # joint 1 sits at the start of the first segment: it turns that segment
    sign = 1.0 if side == "up" else -1.0
    ok, mirror = True, theta.copy()

    def axis_sign(j: int) -> float:   # +1: joint j turns counter-clockwise in the plane
        return float(np.sign(normal @ jac[3:, model.joints[j].idx_v]))

    for t in sorted(targets, key=lambda t: len(_chain_joints(model, t.fid))):
        chain = _chain_joints(model, t.fid)
        end = data.oMf[t.fid].translation
        chord = basis @ (end - start)
        joints = [j for j in chain if j > done]
        mids = [basis @ (data.oMi[j].translation - start) for j in joints]
        inside = [float(np.linalg.norm(m)) >= 1e-9 for m in mids]   # not at the start
        inner = [m for m, i in zip(mids, inside, strict=True) if i]
        if any(sign * _cross2(chord, m) <= 1e-9 for m in inner):
            ok = False
            psi = _angle(chord)
            turn = [2.0 * (psi - _angle(b - a))
                    for a, b in itertools.pairwise([np.zeros(2), *inner, chord])]
            k_link = 0   # the link that starts at the current point
            for j, i in zip(joints, inside, strict=True):
                k_link += i
                if robot.joint_kinds[j - 1] != "prismatic":
                    before = turn[k_link - 1] if k_link > 0 else 0.0
                    mirror[j - 1] += axis_sign(j) * (turn[k_link] - before)
            # the joint at the segment's end (the next segment's first) undoes the last turn
            for j in range(chain[-1] + 1, model.njoints):
                if (model.parents[j] == chain[-1] and robot.joint_kinds[j - 1] != "prismatic"
                        and float(np.linalg.norm(data.oMi[j].translation - end)) < 1e-9):
                    mirror[j - 1] -= axis_sign(j) * turn[-1]
        start, done = end.copy(), chain[-1]
    turned = [k for k, kind in enumerate(robot.joint_kinds) if kind != "prismatic"]
    mirror[turned] = np.arctan2(np.sin(mirror[turned]), np.cos(mirror[turned]))  # (-pi, pi]
    return ok, mirror


#: restarts near a converged seed (spatial arms), whose nearest solution is taken
NEAR_SEED_RESTARTS = 6
#: solutions collected from random restarts when the seed does not converge (spatial arms)
RANDOM_SOLUTIONS = 3


def _search(robot: RobotModel, targets: Sequence[IKTarget], plane_basis: np.ndarray | None,
            branch: str, q_seed: np.ndarray, lo: np.ndarray, hi: np.ndarray, tries: int,
            tol: float, budget: WorkBudget | None = None) -> tuple[np.ndarray | None, float]:
    """(best pose or None, smallest position error [m] met) over deterministic restarts.

    Planar arms: the first pose on the asked branch, from the seed, then random restarts.
    Spatial arms: the solution nearest the seed among those from the seed and a few restarts
    around it; when the seed does not converge, among the first few from random restarts.
    """
    basis = plane_basis if plane_basis is not None else np.eye(3)
    rng = np.random.default_rng(12345)
    sample_lo = np.where(np.isfinite(lo), lo, -np.pi)
    sample_hi = np.where(np.isfinite(hi), hi, np.pi)
    found: list[np.ndarray] = []
    least_err = np.inf
    seed_ok = False
    mirror: np.ndarray | None = None   # planar: the image of the last pose on the wrong branch
    for k in range(tries):
        mirrored = k > 0 and mirror is not None
        if k == 0:
            q0 = q_seed
        elif mirror is not None:
            q0, mirror = mirror, None
        elif seed_ok:   # look around the seed's solution for a nearer one
            q0 = np.clip(q_seed + rng.normal(scale=0.3, size=len(q_seed)), sample_lo, sample_hi)
        else:
            q0 = rng.uniform(sample_lo, sample_hi)
        q, err = _solve_from(robot, targets, basis, q0, lo, hi, budget)
        least_err = min(least_err, err)
        if err <= tol:
            if plane_basis is not None:
                on_branch, image = _branch(robot, targets, q, branch, plane_basis)
                if on_branch:
                    return q, err
                if not mirrored:   # once: the mirror of a mirror's failure is no news
                    mirror = image
                continue
            found.append(q)
            seed_ok = seed_ok or k == 0
        if plane_basis is None and found and (
                (seed_ok and k >= NEAR_SEED_RESTARTS) or len(found) >= RANDOM_SOLUTIONS):
            break
    if not found:
        return None, least_err
    return min(found, key=lambda q: float(np.linalg.norm(q - q_seed))), least_err


def _wrapped(robot: RobotModel, theta: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The same pose with each revolute angle in (-pi, pi] where that stays within its limits."""
    out = theta.copy()
    for k, kind in enumerate(robot.joint_kinds):
        if kind == "prismatic":
            continue
        w = float(np.arctan2(np.sin(theta[k]), np.cos(theta[k])))
        if lo[k] <= w <= hi[k]:
            out[k] = w
    return out


def solve_initial_pose(
    robot: RobotModel,
    targets: Sequence[IKTarget],
    plane_basis: np.ndarray | None,
    branch: str = "up",
    seed: np.ndarray | None = None,
    tries: int = 64,
    tol: float = 1e-9,
    budget: float = IK_WORK_BUDGET,
) -> np.ndarray:
    """Joint angles theta [rad or m] placing every target, within the joint limits.

    Args:
        robot: the robot.
        targets: the points to place (brace points and hand).
        plane_basis: (2, 3) rows u, v of a planar arm's plane, else None (spatial).
        branch: ``up`` or ``down`` (planar arms, see the module docstring).
        seed: start angles for spatial arms, whose nearest solution is taken (zero, clipped
            into the limits, when None).
        tries: number of deterministic random restarts.
        tol: accepted position error [m].
        budget: the work bound [n^2-weighted iterations] (see :data:`IK_WORK_BUDGET`).

    Raises:
        UnreachableError: naming the first target (from the base outwards) that cannot be
            placed together with the ones before it.
        IKBudgetExceeded: the work bound was used up first (what was tried, and how to give
            ``initial_q_rad`` instead).
    """
    _reach_check(robot, targets)
    work = WorkBudget(robot.n, budget)
    try:
        return _solve(robot, targets, plane_basis, branch, seed, tries, tol, work)
    except _OutOfBudget:
        names = ", ".join(t.name for t in targets)
        side = f" on the '{branch}' branch" if plane_basis is not None else ""
        raise IKBudgetExceeded(
            f"{names}: no pose{side} found on this {robot.n}-joint arm within the inverse "
            f"kinematics' work bound ({work.iterations} iterations from {work.starts} starting "
            f"pose{'' if work.starts == 1 else 's'}, the seed then random ones within the joint "
            f"limits; the bound is "
            f"{work.units:.3g} / n^2 iterations); give the initial pose as initial_q_rad, "
            f"{robot.n} angles [rad]") from None


def _solve(robot: RobotModel, targets: Sequence[IKTarget], plane_basis: np.ndarray | None,
           branch: str, seed: np.ndarray | None, tries: int, tol: float,
           budget: WorkBudget) -> np.ndarray:
    """:func:`solve_initial_pose` after the reach check, within ``budget``."""
    model = robot.model
    lo, hi = robot.position_limits()
    lo, hi = np.minimum(lo, hi - 1e-9), np.maximum(hi, lo + 1e-9)
    q_seed = np.clip(np.zeros(robot.n) if seed is None else np.asarray(seed, dtype=float),
                     lo, hi)
    q, err = _search(robot, targets, plane_basis, branch, q_seed, lo, hi, tries, tol, budget)
    if q is not None:
        return _wrapped(robot, q, lo, hi)
    # which target breaks it: add them from the base outwards
    ordered = sorted(targets, key=lambda t: len(_chain_joints(model, t.fid)))
    for m in range(1, len(ordered) + 1):
        q_m, err_m = _search(robot, ordered[:m], plane_basis, branch, q_seed, lo, hi,
                             max(8, tries // 4), tol, budget)
        if q_m is not None:
            continue
        t = ordered[m - 1]
        where = t.where
        why = (f"no pose on the '{branch}' branch" if err_m <= tol
               else f"the closest pose misses by {err_m:.3g} m")
        others = ", ".join(o.name for o in ordered[:m - 1])
        with_others = f" together with {others}" if others else ""
        raise UnreachableError(
            f"{t.name}: {where} is out of reach{with_others} within the joint limits ({why})")
    names = ", ".join(t.name for t in targets)
    why = (f"no pose on the '{branch}' branch" if err <= tol
           else f"the closest pose misses by {err:.3g} m")
    raise UnreachableError(f"{names}: cannot be reached together within the joint limits ({why})")
