"""The record of one run: :class:`SimulationResult` (samples, events, stop, counters)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from bracing.problem import IntegratorStats
from bracing.scenario import Scenario

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class SimulationResult:
    """Samples of one run, every array over the N output times.

    Attributes:
        scenario: the scenario run.
        t: times (N,) [s].
        q, dq: joint angles (N, n) [rad] (one per degree of freedom; a continuous joint's angle),
            velocities [rad/s].
        i: motor currents (N, n) [A].
        v: motor voltages (N, n) [V].
        fn: brace forces (N, p) [N] (0 while a brace is lifted, no columns for a free arm).
        hand, hand_d: hand position and its target (N, 3) [m].
        brace: brace point positions (N, p, 3) [m].
        constraint: brace constraint residuals C / |n| (N, p) [m] (NaN when not braced).
        energy_in: running electrical input per joint (N, n) [J] (Eq. 29).
        losses: running R i^2, viscous, friction loss and normal-force work (N, 4) [J].
        payload_kg: the payload carried (N,) [kg].
        payload_est_kg: the controller's estimate of it (N,) [kg] (NaN without estimator).
        brace_target: the brace targets (N, p, 3) [m] (they move with online and seek
            placement).
        plans: the seek's plans ({"t_s", "brace", "direction", "payload_kg", "offsets_m",
            "costs_J", "step_m", "goal_m", "radius_m"}, see "Seek placement" in
            :mod:`bracing.problem`).
        stop_reason: None for a complete run, else ``painleve``, ``lift_off``, ``diverged``, or a
            limit type (``joint_limit``, ``velocity_limit``, ``effort_limit``,
            ``voltage_limit``) with ``limits = "stop"``.
        stop_message: a one-line reason.
        events: contact and limit events ({"t_s", "type", "brace" or "joint", ...}).
        stats: integrator counters.
        wall_time_s: seconds spent in the engine (without building the model).
        engine: the engine that ran (``native`` or ``python``).
        hand_axes: world axes of the hand task when they are world axes, e.g. (1, 2).
        hand_projection: S (3, 3) onto the hand's task directions (e of Eq. 32 is |S (r - r_d)|).
        joint_names: the joint of each degree of freedom (n,).
        limits: each joint's peaks against its limits (see :mod:`bracing.limits`).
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
    payload_kg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    payload_est_kg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    brace_target: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    plans: list[dict[str, Any]] = field(default_factory=list)
    stop_reason: str | None = None
    stop_message: str = ""
    events: list[dict[str, Any]] = field(default_factory=list)
    stats: IntegratorStats = field(default_factory=IntegratorStats)
    wall_time_s: float = 0.0
    engine: str = ""
    hand_axes: tuple[int, ...] = (1, 2)
    hand_projection: np.ndarray = field(default_factory=lambda: np.diag([0.0, 1.0, 1.0]))
    joint_names: list[str] = field(default_factory=list)
    limits: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.q.shape[1])

    @property
    def p(self) -> int:
        return int(self.fn.shape[1])

    def brace_goal(self) -> np.ndarray:
        """The seeking braces' goals g_k (N, p, 3) [m] at the samples: the goal of the last plan
        before each sample time (a plan at t_r acts after it), the scenario's target before the
        first; the other braces' targets (their own law)."""
        goals = np.array(self.brace_target, dtype=float, copy=True)
        seek = [k for k, b in enumerate(self.scenario.braces[:goals.shape[1]])
                if b.placement == "seek"]
        for k in seek:
            goals[:, k] = goals[0, k]
            for plan in (pl for pl in self.plans if pl["brace"] == k):
                goals[self.t > plan["t_s"], k] = plan["goal_m"]
        return goals

    def summary(self) -> dict[str, Any]:
        """The run's headline numbers, a plain dict of SI values (see :mod:`bracing.metrics`)."""
        from bracing.metrics import summarize

        return summarize(self)

    def to_frame(self) -> pd.DataFrame:
        """The samples as a pandas DataFrame, one row per output time, units in the column
        names (``t_s``, ``q1_rad``, ``i1_A``, ``fn1_N``, ``hand_x_m``, ``E_J``, ...)."""
        import pandas as pd

        n, nb = self.n, self.brace.shape[1]
        cols: dict[str, np.ndarray] = {"t_s": self.t}
        for j in range(n):
            cols[f"q{j + 1}_rad"] = self.q[:, j]
        for j in range(n):
            cols[f"dq{j + 1}_rad_per_s"] = self.dq[:, j]
        for j in range(n):
            cols[f"i{j + 1}_A"] = self.i[:, j]
        for j in range(n):
            cols[f"v{j + 1}_V"] = self.v[:, j]
        for k in range(self.p):
            cols[f"fn{k + 1}_N"] = self.fn[:, k]
        for a, name in enumerate("xyz"):
            cols[f"hand_{name}_m"] = self.hand[:, a]
        for a, name in enumerate("xyz"):
            cols[f"hand_{name}_d_m"] = self.hand_d[:, a]
        for k in range(nb):
            for a, name in enumerate("xyz"):
                cols[f"brace{k + 1}_{name}_m"] = self.brace[:, k, a]
            cols[f"C{k + 1}_m"] = self.constraint[:, k]
        goals = self.brace_goal()
        for k, b in enumerate(self.scenario.braces[:nb]):
            if b.placement in ("online", "seek"):
                for a, name in enumerate("xyz"):
                    cols[f"brace{k + 1}_target_{name}_m"] = self.brace_target[:, k, a]
            if b.placement == "seek":
                for a, name in enumerate("xyz"):
                    cols[f"brace{k + 1}_goal_{name}_m"] = goals[:, k, a]
        for j in range(n):
            cols[f"E{j + 1}_J"] = self.energy_in[:, j]
        cols["E_J"] = self.energy_in.sum(axis=1)
        for c, name in enumerate(("resistive", "viscous", "friction", "normal_work")):
            cols[f"loss_{name}_J"] = self.losses[:, c]
        if len(self.payload_kg) == len(self.t):
            cols["payload_kg"] = self.payload_kg
            cols["payload_est_kg"] = self.payload_est_kg
        return pd.DataFrame(cols)
