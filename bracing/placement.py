"""Brace placement beyond the paper (its Sec. 5: "optimize online bracing position"): the online
brace follows a map, the seeking brace searches without one; the Python twin of
``src/placement.cpp`` (``placement_target``, ``placement_rate``, ``parabola_step``,
``SeekPlanner``, ``prediction_problem``).

The map T(m) gives the optimal brace target for a payload m [kg] (from an optimal-brace map,
interpolated at the run's circle centre): linear between its payload samples, clamped outside.
The target b is a state that moves towards T(m_hat) with a first-order lag and a speed limit,
    u = (T(m_hat) - b) / tau_b,   db/dt = u min(1, v_max / |u|),
so the brace slides along its surface (both b and T lie on it) under force control while the
hand keeps drawing.

The seek (``braces.N.placement = "seek"``) needs no map: b moves by the same law towards a goal g
that :class:`SeekPlanner` re-plans at fixed instants. A plan searches one coordinate of one
brace: it predicts, for a few candidate goals along one direction in the brace's surface, the
energy the arm will draw over one whole circle period after a settle, by running the controller's
own model (the payload it estimates, the friction it believes) from the present state with the
engine itself (:func:`prediction_problem`), and steps to the vertex of the parabola through the
best candidate and its neighbours (:func:`parabola_step`), inside a trust radius that shrinks with
the steps. The equations and every rule: the section "Seek placement" of :mod:`bracing.problem`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bracing.errors import InvalidParameter
from bracing.problem import Problem


@dataclass(frozen=True)
class PlacementMap:
    """T(m) of one brace point.

    Attributes:
        payload_kg: increasing payloads (m,) [kg].
        targets_m: brace targets (m, 3) [m], one per payload.
    """

    payload_kg: np.ndarray
    targets_m: np.ndarray

    def __post_init__(self) -> None:
        m = np.asarray(self.payload_kg, dtype=float).reshape(-1)
        t = np.asarray(self.targets_m, dtype=float).reshape(-1, 3)
        if len(m) < 1 or len(t) != len(m) or np.any(np.diff(m) <= 0) or not (
                np.all(np.isfinite(m)) and np.all(np.isfinite(t))):
            raise InvalidParameter("placement map: need increasing payloads [kg] and one finite "
                                   "target [m] per payload")
        object.__setattr__(self, "payload_kg", m)
        object.__setattr__(self, "targets_m", t)

    def target(self, payload_kg: float) -> np.ndarray:
        """T(m) (3,) [m]: linear in m, clamped at the ends of the map (np.interp's arithmetic,
        for the three coordinates at once)."""
        m, T = self.payload_kg, self.targets_m
        x = float(payload_kg)
        if math.isnan(x):
            return np.full(3, np.nan)
        if x <= m[0]:
            return T[0].copy()
        if x >= m[-1]:
            return T[-1].copy()
        j = int(np.searchsorted(m, x, side="right")) - 1          # m[j] <= x < m[j + 1]
        if x == m[j]:
            return T[j].copy()
        slope = (T[j + 1] - T[j]) / (m[j + 1] - m[j])
        return slope * (x - m[j]) + T[j]


def placement_rate(b: np.ndarray, goal: np.ndarray, time_constant_s: float,
                speed_mps: float) -> np.ndarray:
    """db/dt [m/s]: first-order lag towards ``goal`` [m] with speed limit ``speed_mps``."""
    u = (goal - b) / time_constant_s
    speed = math.sqrt(float(u.dot(u)))      # |u|, as np.linalg.norm computes it
    return u if speed <= speed_mps else u * (speed_mps / speed)


def parabola_step(offsets: np.ndarray, costs: np.ndarray) -> float:
    """The step [m] of one search from increasing candidate ``offsets`` [m] and their ``costs``
    [J] (inf: infeasible): the vertex of the parabola through the best candidate and its two
    neighbours, clipped to them; the best candidate itself at an end of the row, next to an
    infeasible one or for a degenerate bracket; 0 when every candidate is infeasible."""
    f = [float(c) for c in costs]
    x = [float(o) for o in offsets]
    j = 0
    for i in range(1, len(f)):          # the first of equal minima (C++: the same loop)
        if f[i] < f[j]:
            j = i
    if not math.isfinite(f[j]):
        return 0.0
    if j == 0 or j == len(f) - 1 or not (math.isfinite(f[j - 1]) and math.isfinite(f[j + 1])):
        return x[j]
    x0, x1, x2, f0, f1, f2 = x[j - 1], x[j], x[j + 1], f[j - 1], f[j], f[j + 1]
    a, b = (x1 - x0) * (f1 - f2), (x1 - x2) * (f1 - f0)
    den = a - b
    if not den < 0.0:                   # collinear or repeated points: no vertex
        return x1
    vertex = x1 - 0.5 * ((x1 - x0) * a - (x1 - x2) * b) / den
    return min(max(vertex, x0), x2)


@dataclass
class SeekPlanner:
    """The seek's planner over the brace points of one problem (its ``seek_*`` fields).

    State: the goals g_k (p, 3) [m], one search radius [m] per coordinate (brace, direction),
    the payload and time of the last plan, the next coordinate. :meth:`due` says whether to plan
    at a re-plan instant, :meth:`candidates` gives the candidate goals, :meth:`accept` takes the
    step from their predicted costs.
    """

    problem: Problem
    goals_m: np.ndarray = field(init=False)
    coords: list[tuple[int, int]] = field(init=False)
    radius_m: list[float] = field(init=False)
    next: int = 0
    m_plan: float | None = None
    t_plan: float = -math.inf

    def __post_init__(self) -> None:
        pr = self.problem
        self.goals_m = np.array(pr.brace_target_m, dtype=float).reshape(-1, 3).copy()
        self.coords = [(k, a) for k in range(pr.p) if pr.seek[k] for a in range(2)
                       if float(np.abs(pr.seek_directions[k, a]).sum()) > 0.0]
        self.radius_m = [float(pr.seek_radius_max_m)] * len(self.coords)

    def converged(self) -> bool:
        """Every radius is at R_min."""
        return all(r <= self.problem.seek_radius_min_m for r in self.radius_m)

    def due(self, t_s: float, payload_kg: float, all_in_contact: bool) -> bool:
        """Whether to plan at the re-plan instant t_s [s] for the controller's payload [kg]; an
        estimate change beyond ``seek_replan_payload_kg`` restarts every radius at R_max."""
        pr = self.problem
        if not self.coords or not all_in_contact:
            return False
        if self.m_plan is None:
            return True
        if abs(payload_kg - self.m_plan) > pr.seek_replan_payload_kg:
            self.radius_m = [float(pr.seek_radius_max_m)] * len(self.coords)
            return True
        if not self.converged():
            return True
        return pr.seek_refresh_s > 0.0 and t_s - self.t_plan >= pr.seek_refresh_s - 1e-9

    def candidates(self) -> tuple[int, np.ndarray, np.ndarray]:
        """(brace k, offsets (c,) [m], candidate goals (c, 3) [m]) of the next search."""
        pr = self.problem
        k, a = self.coords[self.next]
        d = pr.seek_directions[k, a]
        s = float(d @ (self.goals_m[k] - pr.brace_target_m[k]))
        lim = float(pr.seek_range_m)
        offsets = np.array([min(max(s + self.radius_m[self.next] * u, -lim), lim) - s
                            for u in np.linspace(-1.0, 1.0, int(pr.seek_candidates))])
        return k, offsets, self.goals_m[k][None, :] + offsets[:, None] * d[None, :]

    def accept(self, t_s: float, payload_kg: float, offsets: np.ndarray,
               costs: np.ndarray) -> dict[str, Any]:
        """Take the step of the search whose candidates had ``offsets`` [m] and predicted
        ``costs`` [J]; returns the plan's record (:attr:`bracing.problem.Samples.plans`)."""
        pr = self.problem
        k, a = self.coords[self.next]
        step = parabola_step(offsets, costs)
        self.goals_m[k] = self.goals_m[k] + step * pr.seek_directions[k, a]
        r = self.radius_m[self.next]
        r = min(max(2.0 * abs(step), 0.25 * r, float(pr.seek_radius_min_m)),
                float(pr.seek_radius_max_m))
        self.radius_m[self.next] = r
        self.next = (self.next + 1) % len(self.coords)
        self.m_plan, self.t_plan = float(payload_kg), float(t_s)
        return {"t_s": float(t_s), "brace": int(k), "direction": int(a),
                "payload_kg": float(payload_kg), "offsets_m": [float(o) for o in offsets],
                "costs_J": [float(c) for c in costs], "step_m": float(step),
                "goal_m": [float(g) for g in self.goals_m[k]], "radius_m": float(r)}


def prediction_problem(problem: Problem, t_s: float, payload_kg: float, goals_m: np.ndarray
                       ) -> Problem:
    """The problem of one seek prediction at the re-plan instant t_s [s] (see "Seek placement"
    in :mod:`bracing.problem`): the controller's model with the payload ``payload_kg`` [kg] held
    constant, its friction, no estimator, no noise, no seek, a lift-off a stop, the seek braces
    online towards their ``goals_m`` (p, 3) [m] (one-point maps), and the output times (t_s,
    t_s + settle, t_s + settle + window). Its start state comes from the run (the engine's)."""
    pr = problem
    table = np.array(pr.placement_target_m, dtype=float, copy=True)
    for k in np.flatnonzero(pr.seek):
        table[k, :, :] = np.asarray(goals_m, dtype=float)[k]
    settle, window = float(pr.seek_settle_s), float(pr.seek_window_s)
    t0 = float(t_s)
    return dataclasses.replace(
        pr, payload_schedule_t_s=np.array([t0]), payload_schedule_kg=np.array([payload_kg]),
        friction_K=np.array(pr.control_friction_K, dtype=float, copy=True),
        estimator=False, current_noise_A=0.0, online=np.logical_or(pr.online, pr.seek),
        placement_target_m=table, seek=np.zeros(pr.p, dtype=bool), lift_off_continue=False,
        t_out=np.array([t0, t0 + settle, t0 + settle + window]))
