"""Tracking and convergence, Fig. 7-13 (Sec. 4.3-4.5): nine initial hand positions, braced and
free with the gain sets (a)-(c); the hand error e(t) of Eq. 32 and the error between runs
e_ij(t) of Eq. 33."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bracing.experiments.common import run_scenarios
from bracing.metrics import bound_after, hand_error, pair_error, settle_time
from bracing.paper import TRACKING as PAPER  # Sec. 4.5: the bounds after 3 s
from bracing.result import SimulationResult
from bracing.scenario import load_scenario

#: the nine initial hand positions of Fig. 7 [m]
STARTS: tuple[tuple[float, float], ...] = (
    (0.4, 0.5), (0.5, 0.5), (0.6, 0.5),
    (0.4, 0.4), (0.5, 0.4), (0.6, 0.4),
    (0.4, 0.3), (0.5, 0.3), (0.6, 0.3),
)
#: free-arm gain sets of Fig. 9: (K_p [N/m], K_d [N·s/m])
FREE_GAINS: dict[str, tuple[float, float]] = {"a": (100.0, 33.0), "b": (200.0, 66.0),
                                              "c": (300.0, 100.0)}
BRACED_GAINS = (300.0, 100.0)


@dataclass
class TrackingExperiment:
    """All tracking runs: ``runs[name][k]`` for start k, name in braced, free_a, free_b, free_c."""

    starts: tuple[tuple[float, float], ...]
    runs: dict[str, list[SimulationResult]] = field(default_factory=dict)

    def gains(self, name: str) -> tuple[float, float]:
        return BRACED_GAINS if name == "braced" else FREE_GAINS[name.split("_")[1]]

    def pair_errors(self, name: str) -> dict[tuple[int, int], np.ndarray]:
        """e_ij(t) for every pair i < j (0-based start indices)."""
        rs = self.runs[name]
        return {(i, j): pair_error(rs[i], rs[j])
                for i, j in itertools.combinations(range(len(rs)), 2)}

    def convergence_rows(self, after_s: float = 3.0) -> list[dict[str, Any]]:
        """One row per run set: the bounds after ``after_s`` on both readings of Sec. 4.5 (the
        error between runs e_ij, and the error of the hand e), and when the paper's bound holds."""
        rows = []
        for name, rs in self.runs.items():
            t = rs[0].t
            pe = self.pair_errors(name)
            eij_max = np.max(np.vstack(list(pe.values())), axis=0) if pe else np.zeros_like(t)
            e12 = pe.get((0, 1), np.full_like(t, np.nan))
            e_hand = np.max(np.vstack([hand_error(r)[: len(t)] for r in rs]), axis=0)
            bound = PAPER["braced_bound_m"] if name == "braced" else PAPER["free_bound_m"]
            kp, kd = self.gains(name)
            rows.append({
                "run": name, "kp": kp, "kd": kd,
                "max_eij_after_3s_m": bound_after(t, eij_max, after_s),
                "max_e12_after_3s_m": bound_after(t, e12, after_s),
                "max_hand_error_after_3s_m": bound_after(t, e_hand, after_s),
                "rms_hand_error_m": float(np.mean([np.sqrt(np.mean(hand_error(r) ** 2))
                                                   for r in rs])),
                "paper_bound_m": bound,
                "eij_below_paper_bound_from_s": settle_time(t, eij_max, bound),
                "hand_error_below_paper_bound_from_s": settle_time(t, e_hand, bound),
                "stopped": [r.stop_reason for r in rs if r.stop_reason],
            })
        return rows


def tracking_scenarios(starts: tuple[tuple[float, float], ...] = STARTS,
                       overrides: tuple[str, ...] = ()) -> dict[str, list[Any]]:
    """The scenarios of every tracking run, keyed like :attr:`TrackingExperiment.runs`."""
    out: dict[str, list[Any]] = {"braced": [
        load_scenario("tracking_braced", [f"hand.initial_m=[{y},{z}]", *overrides])
        for y, z in starts]}
    for key, (kp, kd) in FREE_GAINS.items():
        out[f"free_{key}"] = [
            load_scenario("tracking_free", [f"hand.initial_m=[{y},{z}]", f"hand.kp={kp}",
                                            f"hand.kd={kd}", *overrides])
            for y, z in starts]
    return out


def run_tracking(starts: tuple[tuple[float, float], ...] = STARTS,
                 overrides: tuple[str, ...] = (), workers: int | None = None,
                 progress: bool = True, engine: str | None = None) -> TrackingExperiment:
    """Simulate every start braced and free with each gain set."""
    groups = tracking_scenarios(starts, overrides)
    flat = [(name, sc) for name, scs in groups.items() for sc in scs]
    results = run_scenarios([sc for _, sc in flat], workers, "tracking (Fig. 7-13)", progress,
                            engine=engine)
    exp = TrackingExperiment(starts=tuple(starts))
    for (name, _), res in zip(flat, results, strict=True):
        exp.runs.setdefault(name, []).append(res)
    return exp
