"""The whole closed loop by a second route: scipy's Radau (implicit, its own error control)
integrating the right-hand side composed from the readable classes (CoupledDynamics + the
controllers, no compiled fused kernel call) reproduces the simulator's samples."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bracing.scenario import load_scenario
from bracing.simulate import Simulation


@pytest.mark.parametrize("name", ["fig4_braced", "fig4_free"])
def test_second_integrator_and_readable_rhs_agree_with_the_simulator(name: str) -> None:
    sc = load_scenario(name, ["duration_s=2", "output_dt_s=0.05"])
    sim = Simulation(sc)
    res = sim.run()
    active = tuple(range(sim.robot.p)) if sim.braced else ()
    dyn, ctrl = sim.system(active)
    n = sim.robot.n

    def f(t: float, y: np.ndarray) -> np.ndarray:
        q, dq, i = y[:n], y[n:2 * n], y[2 * n:]
        st = dyn.terms(q, dq)
        v = ctrl.voltage(t, st)                      # Eq. 25 or Eq. 31
        ddq, _, di = dyn.rates(st, dq, i, v)         # Eq. 20-22
        return np.concatenate([dq, ddq, di])

    y0 = np.concatenate([sim.q0, np.zeros(2 * n)])
    sol = solve_ivp(f, (0.0, sc.duration_s), y0, method="Radau", t_eval=res.t, rtol=1e-9,
                    atol=1e-11)
    assert sol.success
    # the simulator runs at rtol 1e-6: agreement to that order, relative to each signal's size
    for got, want in ((sol.y[:n].T, res.q), (sol.y[n:2 * n].T, res.dq), (sol.y[2 * n:].T, res.i)):
        scale = np.max(np.abs(want))
        assert np.max(np.abs(got - want)) < 1e-5 * scale, (name, np.max(np.abs(got - want)), scale)
