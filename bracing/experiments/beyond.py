"""Beyond the paper: the fair free baseline and online bracing.

- **Fair baseline.** The paper's free controller (Eq. 31) has no gravity model, so the free arm
  sags and its joints 1-2 pay most of its energy. A free arm with gravity compensation
  (``free_controller = "gravity_compensated"``) asks what the brace saves against a free arm
  that holds its own weight: braced, free (Eq. 31) and free_gc side by side, for the paper's
  arm (Fig. 4 task) and for the UR5 on its table.
- **Online bracing** (the paper's Sec. 5, future work). ``pickup_online``: the hand takes a
  1.0 kg payload at t = 10 s that the controller is not told; it estimates the payload and
  slides the elbow to the energy-optimal brace for it. Compared with the two fixed braces at
  the 0 kg optimum (0.40 m) and the 1.0 kg optimum (0.65 m), and with the seek (no map).
- **Seek, without a map.** ``seek_case_a``: case A of Fig. 14 at 0.6 and 1.2 kg, the elbow
  starting at 0.40 m and at 0.85 m, the payload estimated from 0 kg; the brace target moves to
  the least energy the controller predicts with its own model (``placement = "seek"``). Against
  the optimum ``bracing optimize`` finds on the same cell (E* of Eq. 35) and a run braced there
  from the start, over the last 30 s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bracing.experiments.common import run_scenarios
from bracing.metrics import hand_error
from bracing.result import SimulationResult
from bracing.scenario import load_scenario

#: the three runs of each fair-baseline triple
PAIRS = {
    "planar4r": ("fig4_braced", "fig4_free", "fig4_free_gc"),
    "ur5": ("ur5_table_braced", "ur5_table_free", "ur5_table_free_gc"),
}
#: the fixed braces pickup_online is compared with [m]
FIXED_M = (0.40, 0.65)
#: when the hand takes the payload in pickup_online [s]
PICKUP_S = 10.0
#: the seek runs of case A: (payload [kg], start [m])
SEEK_CASES = ((0.6, 0.40), (0.6, 0.85), (1.2, 0.40), (1.2, 0.85))
#: case A of Eq. 36, the cell of `bracing optimize` (fig16_base)
CASE_A = ("target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]")


def seek_name(payload_kg: float, start_m: float) -> str:
    """``"0.6 kg from 0.40 m"``: the key of a seek run."""
    return f"{payload_kg:.1f} kg from {start_m:.2f} m"


def case_a_optimum(payload_kg: float, engine: str | None) -> float:
    """The y_d2 [m] of least E* (Eq. 35) on case A at ``payload_kg`` [kg], as `bracing optimize
    fig16_base --vary braces.0.target_m.0,braces.0.initial_m.0=0.3:0.9` finds it (its 13 or so
    30 s runs in this process: cheaper than starting workers for them)."""
    from bracing.optimize import DEFAULT_ENGINE, Executor, Variable, minimize

    var = Variable(("braces.0.target_m.0", "braces.0.initial_m.0"), 0.3, 0.9)
    res = minimize("fig16_base", [var], overrides=[f"payload_kg={payload_kg}", *CASE_A],
                   engine=engine or DEFAULT_ENGINE, executor=Executor(workers=1))
    if res.best is None:
        raise RuntimeError(f"case A at {payload_kg} kg: no feasible brace")
    return float(res.best.values[0])


def _seek_numbers(seek: SimulationResult, fixed: SimulationResult, y_opt: float
                  ) -> dict[str, Any]:
    T = float(seek.t[-1])
    last = seek.t >= T - 30.0 - 1e-9
    E, Ef = seek.energy_in.sum(axis=1), fixed.energy_in.sum(axis=1)
    k0 = int(np.argmax(last))
    target = seek.brace_target[:, 0, 1]
    off = np.abs(target - target[-1]) > 0.01
    settled = float(seek.t[int(np.flatnonzero(off)[-1]) + 1]) if off.any() else 0.0
    return {
        "payload_kg": float(seek.scenario.payload_kg),
        "start_m": float(target[0]),
        "final_target_m": float(target[-1]),
        "optimum_m": y_opt,
        "max_distance_to_optimum_last_30s_m": float(np.max(np.abs(target[last] - y_opt))),
        "settled_within_1cm_s": settled,
        "energy_last_30s_J": float(E[-1] - E[k0]),
        "fixed_energy_last_30s_J": float(Ef[-1] - Ef[k0]),
        "max_fn_error_after_1s_N": float(np.max(np.abs(seek.fn[seek.t >= 1.0, 0] - float(
            seek.scenario.braces[0].fn_desired_N)))),
        "plans": len(seek.plans),
        "duration_s": T,
    }


def fixed_overrides(y_m: float) -> list[str]:
    """pickup_online with its brace fixed at y [m] (start and target)."""
    return ['braces.0.placement="fixed"', f"braces.0.initial_m=[{y_m},0.0]",
            f"braces.0.target_m=[{y_m},0.0]"]


def _run_numbers(res: SimulationResult) -> dict[str, Any]:
    e = hand_error(res)
    after = res.t >= 3.0 - 1e-12
    return {
        "energy_J": float(res.energy_in[-1].sum()),
        "rms_hand_error_m": float(np.sqrt(np.mean(e * e))),
        "max_hand_error_after_3s_m": float(np.max(e[after])) if after.any() else None,
        "duration_s": float(res.t[-1]),
        "stop_reason": res.stop_reason,
    }


@dataclass
class BeyondExperiment:
    """The runs: ``triples[arm] = (braced, free, free_gc)``, ``pickup[name]`` for ``online``,
    ``seek`` and the fixed braces ``fixed_0.40``, ``fixed_0.65``; ``seek[name]`` the case A seek
    runs (:func:`seek_name`), ``seek_fixed[payload]`` the run braced at ``optimum[payload]``."""

    triples: dict[str, tuple[SimulationResult, SimulationResult, SimulationResult]]
    pickup: dict[str, SimulationResult]
    seek: dict[str, SimulationResult]
    seek_fixed: dict[float, SimulationResult]
    optimum: dict[float, float]

    def results(self) -> dict[str, Any]:
        fair: dict[str, Any] = {}
        for arm, (braced, free, gc) in self.triples.items():
            row = {"braced": _run_numbers(braced), "free": _run_numbers(free),
                   "free_gc": _run_numbers(gc)}
            eb = row["braced"]["energy_J"]
            row["braced_over_free"] = eb / row["free"]["energy_J"]
            row["braced_over_free_gc"] = eb / row["free_gc"]["energy_J"]
            fair[arm] = row
        online = self.pickup["online"]
        energies = {name: float(r.energy_in[-1].sum()) for name, r in self.pickup.items()}
        best_fixed = min(v for k, v in energies.items() if k.startswith("fixed"))
        late = online.t >= PICKUP_S + 2.0
        true = online.payload_kg[late]
        est_err = (float(np.max(np.abs(online.payload_est_kg[late] - true) / np.maximum(true,
                                                                                     1e-9)))
                   if late.any() else None)
        contact = online.t >= 1.0
        return {
            "fair_baseline": fair,
            "online": {
                "energy_J": energies,
                "saving_vs_best_fixed": 1.0 - energies["online"] / best_fixed,
                "estimate_relative_error_from_2s_after_pickup": est_err,
                "max_fn_error_after_1s_N": float(np.max(np.abs(online.fn[contact, 0] - float(
                    online.scenario.braces[0].fn_desired_N)))),
                "lift_offs": sum(1 for e in online.events if e["type"] == "lift_off"),
                "brace_travel_m": float(np.ptp(online.brace[:, 0, 1])),
                "max_constraint_violation_m": float(np.nanmax(np.abs(online.constraint))),
                "duration_s": float(online.t[-1]),
            },
            "seek": {
                "optimum_m": {f"{m:.1f}": y for m, y in self.optimum.items()},
                "cases": {name: _seek_numbers(res, self.seek_fixed[float(res.scenario.payload_kg)],
                                              self.optimum[float(res.scenario.payload_kg)])
                          for name, res in self.seek.items()},
                "pickup_saving_vs_best_fixed": 1.0 - energies["seek"] / best_fixed
                if "seek" in energies else None,
                "pickup_over_map": energies["seek"] / energies["online"]
                if "seek" in energies else None,
            },
        }


def run_beyond(workers: int | None = None, progress: bool = True, engine: str | None = None,
               quick: bool = False, reuse: dict[str, SimulationResult] | None = None
               ) -> BeyondExperiment:
    """Run the fair-baseline triples and pickup_online with its two fixed braces.

    Args:
        workers: processes (None: every core).
        progress: show a progress bar.
        engine: ``native`` or ``python`` (None: the default).
        quick: shorter runs (10 s triples, 5 s UR5, 15 s pickup, 40 s seek).
        reuse: results already run, by scenario name (the energy experiment's fig4 pair).
    """
    reuse = dict(reuse or {})
    durations = ({"planar4r": 10.0, "ur5": 5.0} if quick else {})
    names: list[tuple[str, str, list[str]]] = []
    for arm, triple in PAIRS.items():
        extra = [f"duration_s={durations[arm]}"] if arm in durations else []
        for name in triple:
            if not (name in reuse and not extra):
                names.append((arm, name, extra))
    pickup_extra = ["duration_s=15"] if quick else []
    jobs = [(("pickup", "online"), load_scenario("pickup_online", pickup_extra)),
            (("pickup", "seek"), load_scenario("pickup_online",
                                               ["braces.0.placement=seek", *pickup_extra]))]
    jobs += [(("pickup", f"fixed_{y:.2f}"), load_scenario("pickup_online",
                                                          [*fixed_overrides(y), *pickup_extra]))
             for y in FIXED_M]
    jobs += [((arm, name), load_scenario(name, extra)) for arm, name, extra in names]
    seek_extra = ["duration_s=40"] if quick else []
    optimum = {m: case_a_optimum(m, engine) for m in sorted({m for m, _ in SEEK_CASES})}
    jobs += [(("seek", seek_name(m, y)), load_scenario("seek_case_a", [
        f"payload_kg={m}", f"braces.0.initial_m=[{y},0]", f"braces.0.target_m=[{y},0]",
        *seek_extra])) for m, y in SEEK_CASES]
    jobs += [(("seek_fixed", f"{m}"), load_scenario("seek_case_a", [
        f"payload_kg={m}", "braces.0.placement=fixed", f"braces.0.initial_m=[{y},0]",
        f"braces.0.target_m=[{y},0]", *seek_extra])) for m, y in optimum.items()]
    results = run_scenarios([sc for _, sc in jobs], workers, "beyond the paper", progress,
                            engine=engine)
    by_key = {key: res for (key, _), res in zip(jobs, results, strict=True)}
    for name, res in reuse.items():
        for arm, triple in PAIRS.items():
            if name in triple and arm not in durations:
                by_key[(arm, name)] = res
    triples = {arm: tuple(by_key[(arm, name)] for name in triple)
               for arm, triple in PAIRS.items()}
    pickup = {k[1]: v for k, v in by_key.items() if k[0] == "pickup"}
    seek = {k[1]: v for k, v in by_key.items() if k[0] == "seek"}
    seek_fixed = {float(k[1]): v for k, v in by_key.items() if k[0] == "seek_fixed"}
    return BeyondExperiment(triples=triples, pickup=pickup, seek=seek,  # type: ignore[arg-type]
                            seek_fixed=seek_fixed, optimum=optimum)
