"""The Python engine: the readable reference of :mod:`bracing.problem` (the Python twin of
``src/simulate.cpp``: one run, its segments, output samples, events and stops).

Numpy and Pinocchio's Python bindings only: the closed loop of :mod:`bracing.closed_loop`
(composed from the classes of the paper's equations, see its docstring and docs/native.md for
the file-by-file map to the C++ core), integrated by our own Dormand-Prince 5(4)
(:mod:`bracing.integrate`) with the contact events of :mod:`bracing.events`. It shares no
arithmetic with the C++ core: it is the reference of the tests and the fallback where no
compiler was found. The payload enters as inertia of the Pinocchio model (the C++ core adds it
as a point mass; the two agree, see the module docstring of :mod:`bracing.problem`).

Speed: by default a pair of contact/control sets with at most one brace point each runs through
the closed loop's fast copy (:mod:`bracing.closed_loop_fused`: the same numbers bit for bit, a
third of the time); ``run(problem, fused=False)`` evaluates every set with the classes only.
The default stays the fast copy because the two give the same samples, steps and events
(tests/test_python_engine.py), and this engine is the whole simulator where the C++ core is not
built.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from bracing.closed_loop import ClosedLoop, Layout
from bracing.dynamics import PainleveStop
from bracing.events import ContactEvents, LiftOffStop
from bracing.integrate import IntegratorStats, StepCollapse
from bracing.placement import SeekPlanner, prediction_problem
from bracing.problem import Problem, Samples
from bracing.rigid_body import positions

__all__ = ["ClosedLoop", "Layout", "Recorder", "Seek", "run"]

Points = tuple[int, ...]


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
                points = positions(loop.plant.model, loop.sample_data,
                                   loop.q_of(y[loop.layout.theta]), list(pr.brace_fids))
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



class Seek:
    """The seek of one run (the section "Seek placement" of :mod:`bracing.problem`): at each
    re-plan instant the planner's search, its candidates predicted by this engine from the
    run's state, the new goal handed to the closed loop (the twin of the C++ ``Seek``)."""

    def __init__(self, loop: ClosedLoop, events: ContactEvents) -> None:
        self.loop, self.events = loop, events
        self.planner = SeekPlanner(loop.problem)
        self.times = set(loop.problem.replan_times().tolist())
        self.plans: list[dict[str, Any]] = []

    def at(self, t: float, y: np.ndarray) -> None:
        """The re-plan instant t [s] (a segment's end) with the run's state y there."""
        loop, pr = self.loop, self.loop.problem
        if t not in self.times:
            return
        m = float(y[loop.layout.m_hat]) if pr.estimator else loop.payload(t)
        full = len(self.events.contact) == pr.p
        if not self.planner.due(t, m, full):
            return
        k, offsets, candidates = self.planner.candidates()
        costs = []
        for c in candidates:
            goals = self.planner.goals_m.copy()
            goals[k] = c
            costs.append(self.predict(t, y, m, goals))
        self.plans.append(self.planner.accept(t, m, offsets, np.array(costs)))
        loop.goals[k] = self.planner.goals_m[k].copy()

    def predict(self, t: float, y: np.ndarray, m: float, goals: np.ndarray) -> float:
        """The energy [J] of the scored window of one prediction (+inf when it stops)."""
        loop = self.loop
        pp = prediction_problem(loop.problem, t, m, goals)
        lay, play = loop.layout, Layout(pp)
        y0 = np.zeros(play.size)
        y0[play.theta], y0[play.dtheta] = y[lay.theta], y[lay.dtheta]
        y0[play.i] = loop.measured_current(t, y[lay.i])          # what the controller reads
        for k in play.online:
            y0[play.b[k]] = y[lay.b[k]]
        s = run(pp, fused=loop.fused, start=y0)
        if s.stop_reason is not None or len(s.t) < 3:
            return float("inf")
        E = s.energy_in.sum(axis=1)
        cost = float(E[2] - E[1])
        return cost if np.isfinite(cost) else float("inf")


def run(problem: Problem, progress: Callable[[float], None] | None = None, *,
        fused: bool = True, start: np.ndarray | None = None) -> Samples:
    """Solve ``problem`` (see :mod:`bracing.problem`) and return its samples (``fused``: the
    fast copy for sets of at most one point, see the module docstring; False: the classes
    only; ``start``: the state at t_out[0] (a seek prediction), else the problem's initial
    state)."""
    loop = ClosedLoop(problem, fused)
    rec = Recorder(loop, progress)
    t_out = problem.t_out
    y = loop.initial_state() if start is None else np.array(start, dtype=float)
    stats = IntegratorStats()
    events = ContactEvents(loop, t_out, rec.record, problem.braced)
    seek = Seek(loop, events) if np.any(problem.seek) else None
    stop_reason, stop_message = None, ""
    t0 = time.perf_counter()
    try:
        events.record_start(y)
        for a, b, ma, mb in problem.segments():
            loop.segment = (a, b, ma, mb)
            y = events.integrate(a, y, b, stats)
            if seek is not None:
                seek.at(b, y)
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
    return Samples(t=t_out[:last].copy(), **cols, events=events.events,
                   plans=[] if seek is None else seek.plans, stop_reason=stop_reason,
                   stop_message=stop_message, steps=stats.steps, rejected=stats.rejected,
                   evaluations=stats.evaluations, jacobians=0, engine="python",
                   wall_time_s=wall)
