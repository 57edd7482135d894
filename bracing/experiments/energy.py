"""Energy, Fig. 3-6 (Sec. 4.2): the braced run and its free twin, E(t) of Eq. 29-30 and the
motor currents and voltages."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bracing.experiments.common import run_scenarios
from bracing.metrics import energy, hand_error
from bracing.paper import ENERGY as PAPER  # what the paper says (Sec. 4.2)
from bracing.result import SimulationResult
from bracing.scenario import load_scenario

__all__ = ["PAPER", "EnergyExperiment", "run_energy"]


@dataclass
class EnergyExperiment:
    """The Fig. 3-6 pair."""

    braced: SimulationResult
    free: SimulationResult

    def results(self) -> dict[str, Any]:
        Eb, Ef = float(energy(self.braced)[-1]), float(energy(self.free)[-1])
        def mean_abs(res: SimulationResult, name: str, j: int) -> float:
            return float(np.mean(np.abs(getattr(res, name)[:, j])))

        i_ratio = [mean_abs(self.braced, "i", j) / mean_abs(self.free, "i", j)
                   for j in range(self.braced.n)]
        v_ratio = [mean_abs(self.braced, "v", j) / mean_abs(self.free, "v", j)
                   for j in range(self.braced.n)]
        return {
            "braced_J": Eb,
            "free_J": Ef,
            "ratio": Eb / Ef,
            "per_joint_braced_J": self.braced.energy_in[-1].tolist(),
            "per_joint_free_J": self.free.energy_in[-1].tolist(),
            "mean_abs_current_ratio": i_ratio,
            "mean_abs_voltage_ratio": v_ratio,
            "rms_hand_error_braced_m": float(np.sqrt(np.mean(hand_error(self.braced) ** 2))),
            "rms_hand_error_free_m": float(np.sqrt(np.mean(hand_error(self.free) ** 2))),
            "mean_fn_N": float(np.mean(self.braced.fn[:, 0])),
        }


def run_energy(overrides: tuple[str, ...] = (), workers: int | None = None,
               progress: bool = True, engine: str | None = None) -> EnergyExperiment:
    """Simulate ``fig4_braced`` and ``fig4_free`` (with the same overrides)."""
    scs = [load_scenario("fig4_braced", overrides), load_scenario("fig4_free", overrides)]
    braced, free = run_scenarios(scs, workers, "energy (Fig. 3-6)", progress, engine=engine)
    return EnergyExperiment(braced, free)
