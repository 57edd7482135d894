"""The drives' start (issue 15, item 14): ``motor.initial_current`` and the peak |v| a run asks.

``pickup_online`` used to start its current-controlled drives (20 V/A) from i(0) = 0, so its
loop asked K_i tau(0) / K_m = 862 V of joint 3 at t = 0. A current-controlled drive now starts
with the currents of its initial command, i(0) = K_m^-1 tau(0) (``auto``), the paper's
voltage-driven runs keep i(0) = 0, and where a scenario sets a voltage limit the summary and
the CLI show the peak |v| beside it.

The bound on the start (docs/assumptions.md, row 64): every shipped scenario drives the paper's
motor (K_t 0.2 N·m/A, R 0.6 ohm, L 0.1 H; only the reduction k differs, which does not change
the voltage the motor takes), so none may ask it for more in its first 0.1 s than the paper's
own runs do (kept bit for bit; computed here from them: the tracking runs, whose hand starts up
to 0.5 m off the circle, ask 106 V under Eq. 25), nor more than its own supply where it sets one.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import power_balance

from bracing.engines import native_available
from bracing.scenario import Motor, load_scenario, scenario_names
from bracing.simulation import Simulation

EXE = Path(sys.executable).with_name("bracing")
ENGINE = "native" if native_available() else "python"
PAPER = ("fig4_braced", "fig4_free", "fig4_free_gc", "fig16_base", "tracking_braced",
         "tracking_free")
START_S = 0.1


def _start_peak(name: str, *sets: str) -> tuple[np.ndarray, Simulation]:
    """Peak |v| (n,) [V] over the first 0.1 s of a scenario (run for 0.1 s)."""
    sim = Simulation(load_scenario(name, [f"duration_s={START_S}", *sets]))
    res = sim.run(engine=ENGINE)
    assert res.stop_reason is None, (name, res.stop_message)
    return np.abs(res.v[res.t <= START_S + 1e-12]).max(axis=0), sim


@pytest.fixture(scope="module")
def paper_bound() -> float:
    """The most the paper's own runs ask of the motor over their first 0.1 s [V]."""
    return max(float(_start_peak(name)[0].max()) for name in PAPER)


def test_no_shipped_scenario_asks_its_motor_for_more_at_the_start_than_the_paper(
        paper_bound: float) -> None:
    """Every shipped scenario: the paper's motor, and its peak |v| over the first 0.1 s within
    the paper's own (and within its supply where it sets one). pickup_online started from
    i(0) = 0 (``initial_current = "zero"``, no supply) asks 862 V: 8 times the bound."""
    defaults = Motor()
    assert 100.0 < paper_bound < 110.0            # tracking_*: 106 V at t = 0 (Eq. 25)
    for name in scenario_names():
        sc = load_scenario(name)
        for field in ("Kt", "R", "L"):              # the premise: the paper's motor
            assert getattr(sc.motor, field) == getattr(defaults, field), (name, field)
        peak, sim = _start_peak(name)
        assert peak.max() <= paper_bound + 1e-9, (name, peak)
        assert np.all(peak <= sim.voltage_limit + 1e-9), (name, peak, sim.voltage_limit)
    before, _ = _start_peak("pickup_online", 'motor.initial_current="zero"', 'limits="report"',
                            "motor.voltage_limit_V=null")
    assert before.max() > 8 * paper_bound          # the 862 V on joint 3
    assert int(np.argmax(before)) == 2


def test_a_current_controlled_drive_starts_in_electrical_equilibrium() -> None:
    """pickup_online (``auto``: its drives have a current loop): i(0) = tau(0) / K_m, so its
    loop's error is zero and v(0) = K_v tau(0) + K_m dq(0) = R i(0) (K_v = R / K_m, dq(0) = 0):
    di/dt(0) = (v - R i - K_m dq) / L = 0. The same with ``command`` for the paper's
    voltage-driven arm; with ``zero`` (and ``auto`` there) i(0) = 0 as the paper starts."""
    for name, sets in (("pickup_online", ()), ("fig4_braced", ('motor.initial_current='
                                                               '"command"',))):
        sim = Simulation(load_scenario(name, ["duration_s=0.05", *sets]))
        res = sim.run(engine=ENGINE)
        R = sim.drive.R
        assert np.abs(res.i[0]).max() > 1.0, name                  # a real start current
        np.testing.assert_allclose(res.v[0], R * res.i[0], rtol=1e-9, atol=1e-9)
    for name in PAPER:
        res = Simulation(load_scenario(name, ["duration_s=0.05"])).run(engine=ENGINE)
        assert np.all(res.i[0] == 0.0), name


@pytest.mark.skipif(not native_available(), reason="the native core is not built")
def test_both_engines_start_from_the_same_currents() -> None:
    sim = Simulation(load_scenario("pickup_online", ["duration_s=0.05"]))
    a, b = sim.run(engine="native"), sim.run(engine="python")
    np.testing.assert_allclose(a.i[0], b.i[0], rtol=1e-12)
    assert np.abs(a.i[0]).max() > 1.0


def test_the_power_balance_closes_from_a_start_with_current() -> None:
    """fig4_braced with i(0) = K_m^-1 tau(0): the drives hold L i(0)^2 / 2 at t = 0 (E of Eq. 29
    starts at 0 J and does not count it), and the balance of tests/test_energy_balance.py closes
    with the magnetic energy's change from that start."""
    res = Simulation(load_scenario("fig4_braced", ['motor.initial_current="command"',
                                                   "duration_s=5"])).run(engine=ENGINE)
    residual, e_in, parts = power_balance(res)
    assert 0.5 * 0.1 * float(np.sum(res.i[0] ** 2)) > 10.0     # L = 0.1 H: a real start
    assert np.abs(residual).max() < 1e-4 * abs(e_in[-1]) + 1e-6 * abs(parts["d_mag"])


def test_the_peak_voltage_is_shown_beside_the_supply(tmp_path: Path) -> None:
    """Where ``motor.voltage_limit_V`` is set: ``voltage_limit_V`` beside ``max_abs_voltage_V``
    in summary.json and --json, and a line of the text summary; without one, neither (the
    paper's summaries as they were)."""
    proc = subprocess.run([str(EXE), "simulate", "pickup_online", "--quiet", "--set",
                           "duration_s=1", "--out", "run"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    keys = list(summary)
    assert keys.index("voltage_limit_V") == keys.index("max_abs_voltage_V") + 1
    assert summary["voltage_limit_V"] == [48.0] * 4
    assert max(summary["max_abs_voltage_V"]) <= 48.0
    line = next(x for x in proc.stdout.splitlines() if x.startswith("max_abs_voltage_V"))
    peaks = ", ".join(f"{v:.4g}" for v in summary["max_abs_voltage_V"])
    assert line.split(None, 1)[1] == f"[{peaks}] V (limits ±48, ±48, ±48, ±48 V)"
    proc = subprocess.run([str(EXE), "simulate", "fig4_braced", "--json", "--set",
                           "duration_s=0.2"], capture_output=True, text=True, cwd=tmp_path,
                          timeout=300)
    assert proc.returncode == 0 and "voltage_limit_V" not in json.loads(proc.stdout)
