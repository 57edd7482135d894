"""The seeking brace (issue 16): ``braces.N.placement = "seek"`` finds the brace position of
least energy while the task runs, without a map and without the true payload.

The planner's rule on curves whose minimum is known; the two engines' planner, noise and whole
seek runs against each other; the prediction against what the plant then does; the figures the
issue asks for (case A of the paper at 0.6 and 1.2 kg from both sides against the optimum that
``bracing optimize`` finds on the same cell, ``pickup_online`` against its map and its fixed
braces, the UR5 on its table) and its robustness (a payload change, sensor noise, a friction
coefficient the controller does not know). The 120 s runs are marked slow (they run in CI).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np
import pytest

from bracing.engines import native_available
from bracing.errors import BracingError
from bracing.placement import SeekPlanner, parabola_step
from bracing.scenario import load_scenario
from bracing.sensors import SensorNoise, knot_value
from bracing.simulation import Simulation

ENGINE = "native" if native_available() else "python"
needs_native = pytest.mark.skipif(not native_available(), reason="the native core is not built")
#: case A of the paper (Eq. 36), the cell of `bracing optimize` (fig16_base)
CELL = ["target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]"]


def _run(name: str, *sets: str, engine: str = ENGINE) -> Any:
    return Simulation(load_scenario(name, list(sets))).run(engine=engine)


def _energy(res: Any, t0: float, t1: float) -> float:
    """E(t1) - E(t0) of Eq. 30 [J] at output samples."""
    E = res.energy_in.sum(axis=1)
    return float(E[int(np.argmin(np.abs(res.t - t1)))] - E[int(np.argmin(np.abs(res.t - t0)))])


@functools.cache
def optimum(payload_kg: float, *sets: str) -> float:
    """The y_d2 [m] of least E* (Eq. 35, 3-30 s) on case A that `bracing optimize` finds (its
    scan and Brent's method, the README's command)."""
    from bracing.optimize import Executor, Variable, minimize

    var = Variable(("braces.0.target_m.0", "braces.0.initial_m.0"), 0.3, 0.9)
    res = minimize("fig16_base", [var], overrides=[f"payload_kg={payload_kg}", *CELL, *sets],
                   engine=ENGINE, executor=Executor(workers=1))
    assert res.best is not None
    return float(res.best.values[0])


# ------------------------------------------------------------------------- the planner's rule
def _planner(**fields: Any) -> SeekPlanner:
    pb = Simulation(load_scenario("seek_case_a", ["duration_s=2"])).problem()
    return SeekPlanner(dataclasses.replace(pb, **fields))


def _search(f: Any, start: float, **fields: Any) -> tuple[SeekPlanner, int]:
    pl = _planner(**fields)
    pl.goals_m[0, 1] = start
    plans, t = 0, 0.5
    while pl.due(t, 0.0, True) and plans < 40:
        _, offsets, goals = pl.candidates()
        pl.accept(t, 0.0, offsets, np.array([f(g[1]) for g in goals]))
        plans, t = plans + 1, t + 0.5
    return pl, plans


def test_the_step_is_the_vertex_of_a_parabola() -> None:
    x = np.linspace(-0.2, 0.2, 5)
    assert parabola_step(x, 3.0 * (x - 0.07) ** 2 + 1.0) == pytest.approx(0.07, abs=1e-15)
    assert parabola_step(x, -x) == pytest.approx(0.2)             # the best at an end: go there
    assert parabola_step(x, np.array([9.0, math.inf, 1.0, 2.0, 3.0])) == 0.0   # a hole beside it
    assert parabola_step(x, np.full(5, math.inf)) == 0.0          # nothing feasible: stay
    assert parabola_step(x, np.ones(5)) == -0.2                   # a flat row: the first


@pytest.mark.parametrize("start", [0.4, 0.85, 0.2])
def test_the_search_finds_the_minimum_of_an_asymmetric_curve(start: float) -> None:
    """A horseshoe like Figs. 16-22 (steep on the inside): the goal ends within 0.3 mm of its
    minimum, in a few plans."""
    def f(y: float) -> float:
        return 5e4 * (y - 0.586) ** 2 + 2e5 * max(0.586 - y, 0.0) ** 3

    pl, plans = _search(f, start, brace_target_m=np.array([[0.0, start, 0.0]]))
    assert pl.converged() and abs(pl.goals_m[0, 1] - 0.586) < 3e-4, (pl.goals_m, plans)
    assert plans <= 8


def test_the_search_stays_out_of_infeasible_goals_and_within_its_range() -> None:
    pl, _ = _search(lambda y: (y - 0.1) ** 2 if y > 0.3 else math.inf, 0.5)
    assert 0.3 < pl.goals_m[0, 1] < 0.32      # the minimum lies where predictions stop
    pl, _ = _search(lambda y: (y - 2.0) ** 2, 0.4, seek_range_m=0.3)
    assert pl.goals_m[0, 1] == pytest.approx(0.7)   # 0.3 m from the scenario's target


def test_when_the_planner_plans() -> None:
    pl = _planner()
    assert not pl.due(0.5, 0.0, False)                 # a lifted brace: never
    assert pl.due(0.5, 0.0, True)                      # the first time
    for _ in range(6):
        _, offsets, _ = pl.candidates()
        pl.accept(0.5, 0.0, offsets, offsets ** 2)     # the minimum at the goal
    assert pl.radius_m == [0.01] and pl.converged()
    assert not pl.due(1.0, 0.04, True)                 # converged, the estimate within 0.05 kg
    assert pl.due(30.5, 0.0, True)                     # refresh_s = 30 s after the last plan
    assert pl.due(1.0, 0.06, True) and pl.radius_m == [0.2]   # the estimate moved: search again


@needs_native
def test_both_engines_take_the_same_step() -> None:
    from bracing.engines import probes

    rng = np.random.default_rng(5)
    for _ in range(200):
        x = np.sort(rng.uniform(-0.3, 0.3, 5))
        f = rng.normal(size=5) * 100.0
        f[rng.random(5) < 0.1] = math.inf
        assert probes.seek_step(x, f) == parabola_step(x, f)


# --------------------------------------------------------------------------- sensor noise
@needs_native
def test_both_engines_have_the_same_noise() -> None:
    from bracing.engines import probes

    t = np.random.default_rng(1).uniform(-3.0, 200.0, 400)
    ours = SensorNoise(17, 4, 0.01)
    py = np.array([ours.at(float(s)) for s in t])
    assert np.abs(probes.sensor_noise(17, 4, 0.01, t) - py).max() <= 1e-15 * np.abs(py).max()


def test_the_noise_has_unit_mean_square_and_is_smooth() -> None:
    """Knot values N(0, 1) (1e5 of them); n(t) of mean square 1; C^2 at a knot (one-sided
    second differences agree); another seed or channel gives other values."""
    xi = np.array([knot_value(3, 0, m) for m in range(-50_000, 50_000)])
    assert abs(xi.mean()) < 0.01 and abs(xi.std() - 1.0) < 0.01
    noise = SensorNoise(3, 2, 0.01)
    ts = np.arange(0.0, 100.0, 0.0013)
    n = np.array([noise.at(float(s)) for s in ts])
    assert abs(np.sqrt((n ** 2).mean()) - 1.0) < 0.03
    h = 1e-5                       # one-sided second differences at knots: n'' is continuous
    for knot in (0.37, 12.0, 55.55):
        d2 = [(noise.at(knot + s * 2 * h)[0] - 2 * noise.at(knot + s * h)[0]
               + noise.at(knot)[0]) / h ** 2 for s in (-1, 1)]
        assert abs(d2[0] - d2[1]) < 0.01 / 0.01 ** 2, (knot, d2)   # n'' ~ 1 / dt^2 = 1e4 s^-2
    assert knot_value(3, 0, 5) != knot_value(4, 0, 5) != knot_value(3, 1, 5)


# ---------------------------------------------------------------------- the engines, a run
def test_a_seek_run_is_the_same_in_both_engines() -> None:
    """A short seek (circle period 5 s, 3 candidates, 3 s settle, plans at 4 and 8 s) in the
    Python engine and the native core: the same plans and samples to the integration
    tolerance (the two share no arithmetic)."""
    if not native_available():
        pytest.skip("the native core is not built")
    sets = ["payload_kg=0.6", "duration_s=12", "placement.settle_s=3", "placement.replan_s=4",
            "placement.candidates=3", "target.period_s=5", "sensors.current_noise_A=0.1",
            "braces.0.controller_friction_K=0.12"]
    nat, py = (_run("seek_case_a", *sets, engine=e) for e in ("native", "python"))
    assert len(nat.plans) == len(py.plans) == 2
    for a, b in zip(nat.plans, py.plans, strict=True):
        assert a["t_s"] == b["t_s"] and a["offsets_m"] == pytest.approx(b["offsets_m"], abs=1e-12)
        assert np.allclose(a["costs_J"], b["costs_J"], rtol=1e-5)
        assert np.allclose(a["goal_m"], b["goal_m"], atol=1e-6)
    assert abs(nat.plans[0]["step_m"]) > 0.1               # it moved (0.2 m, then 0.02 m)
    assert np.abs(nat.brace_target - py.brace_target).max() < 1e-6
    E_n, E_p = nat.energy_in.sum(axis=1), py.energy_in.sum(axis=1)
    assert np.abs(E_n - E_p).max() <= 1e-6 * E_n[-1]
    # the estimate integrates the noisy currents (100 Hz knots): 4e-6 kg apart, measured
    assert np.abs(nat.payload_est_kg - py.payload_est_kg).max() < 2e-5


def test_the_prediction_is_what_the_plant_then_does() -> None:
    """With the model right (the payload known, the friction known), the cost a plan predicts
    for keeping the goal is the energy the run then draws over that window."""
    res = _run("seek_case_a", "estimator.enabled=false", "duration_s=55")
    refresh = [p for p in res.plans if p["t_s"] == 32.0]
    assert len(refresh) == 1 and abs(refresh[0]["step_m"]) < 1e-4   # converged: it stays
    plan = refresh[0]
    centre = plan["costs_J"][len(plan["costs_J"]) // 2]             # the offset-0 candidate
    assert plan["offsets_m"][len(plan["offsets_m"]) // 2] == 0.0
    sc = res.scenario
    t0 = plan["t_s"] + sc.placement.settle_s
    assert _energy(res, t0, t0 + sc.target.period_s) == pytest.approx(centre, rel=2e-5)


# ------------------------------------------------------------------- what the issue asks
CASES = {"0.6 kg from 0.40 m": (0.6, 0.40), "0.6 kg from 0.85 m": (0.6, 0.85),
         "1.2 kg from 0.40 m": (1.2, 0.40), "1.2 kg from 0.85 m": (1.2, 0.85)}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_case_a_settles_near_the_optimum_of_bracing_optimize(case: str) -> None:
    """120 s, no map, the payload estimated from 0 kg: over the last 30 s the target is within
    0.03 m of the optimum `bracing optimize` finds on the cell (E* objective), and the energy
    of those 30 s within 5 % of a run braced there from the start (measured: 0.016 m, -0.4 % at
    0.6 kg, -0.2 % at 1.2 kg: the seek settles at the steady-state optimum, which the E*
    objective, holding the first circle's transient, puts 0.016 m further in). The brace stays
    on the floor and f_n at f_nd while it slides."""
    m, start = CASES[case]
    y_opt = optimum(m)
    seek = _run("seek_case_a", f"payload_kg={m}", f"braces.0.initial_m=[{start},0]",
                f"braces.0.target_m=[{start},0]")
    fixed = _run("seek_case_a", f"payload_kg={m}", "braces.0.placement=fixed",
                 f"braces.0.initial_m=[{y_opt},0]", f"braces.0.target_m=[{y_opt},0]")
    assert seek.stop_reason is None and fixed.stop_reason is None
    last = seek.t >= 90.0
    assert np.abs(seek.brace_target[last, 0, 1] - y_opt).max() <= 0.03, y_opt
    e_seek, e_fixed = _energy(seek, 90.0, 120.0), _energy(fixed, 90.0, 120.0)
    assert e_seek <= 1.05 * e_fixed, (e_seek, e_fixed)
    assert np.nanmax(np.abs(seek.constraint)) < 1e-9
    assert np.abs(seek.fn[seek.t >= 1.0, 0] - 30.0).max() < 1.5


@pytest.mark.slow
def test_pickup_online_seeks_against_the_map_and_the_fixed_braces() -> None:
    """The 1 kg pick-up of pickup_online with seek instead of the map, over 30 s and 120 s:
    cheaper than either fixed brace; the map is better by less than 5 % at 30 s (measured
    3.0 %) and 1 % at 120 s (0.6 %), all of it in the 20 s after the pick-up (the map reads
    the optimum for the estimate at once, the seek searches for it: ~0.5 s later, two
    plans); from 30 s on the seek costs no more than the map (it holds the steady optimum,
    the map the E* one)."""
    seek = _run("pickup_online", "braces.0.placement=seek", "duration_s=120")
    runs = {"map": _run("pickup_online", "duration_s=120"),
            "0.40": _run("pickup_online", "braces.0.placement=fixed", "duration_s=120"),
            "0.65": _run("pickup_online", "braces.0.placement=fixed", "duration_s=120",
                         "braces.0.initial_m=[0.65,0]", "braces.0.target_m=[0.65,0]")}
    for T in (30.0, 120.0):
        e = {k: _energy(r, 0.0, T) for k, r in runs.items()}
        s = _energy(seek, 0.0, T)
        assert s < e["0.40"] and s < e["0.65"], (T, s, e)
        assert e["map"] < s < (1.05 if T == 30.0 else 1.01) * e["map"], (T, s, e)
    assert _energy(seek, 30.0, 120.0) <= 1.001 * _energy(runs["map"], 30.0, 120.0)
    assert np.nanmax(np.abs(seek.constraint)) < 1e-9
    # pickup_online's 48 V supply (row 64): the seek's first move after the pick-up asks joint 2
    # for more for ~20 ms (its moves do not know the supply), and only then does f_n leave
    # f_nd by more than 2 N (measured 8.9 N at 10.51 s); without the supply 1.3 N at most
    err = np.abs(seek.fn[:, 0] - 30.0)
    clipped = seek.t[np.isclose(np.abs(seek.v), 48.0, rtol=0, atol=1e-9).any(axis=1)]
    for t in seek.t[(seek.t >= 1.0) & (err > 2.0)]:
        assert np.any((clipped <= t + 1e-9) & (clipped >= t - 0.1)), t
    free = _run("pickup_online", "braces.0.placement=seek", 'limits="report"',
                "motor.voltage_limit_V=null")
    assert np.abs(free.fn[free.t >= 1.0, 0] - 30.0).max() < 2.0


@pytest.mark.slow
def test_the_ur5_seeks_its_forearm_place_on_the_table() -> None:
    """The UR5 slides its forearm in both table directions (x, then y, in turn) to a place
    that costs 15 % less per circle period than where it started, and that place is a minimum:
    braced there from the start (independent runs, each from its own inverse kinematics),
    1 cm off along x or y costs more (these told the payload, 0 kg: the estimate's 5 g
    offset, the smooth clip's, moves them all alike)."""
    seek = _run("ur5_table_seek", "duration_s=12", "placement.refresh_s=0")
    assert seek.stop_reason is None and {p["direction"] for p in seek.plans} == {0, 1}
    goal = seek.brace_target[-1, 0]
    assert np.abs(goal - seek.plans[-1]["goal_m"]).max() < 1e-3      # arrived
    assert np.nanmax(np.abs(seek.constraint)) < 1e-9
    assert np.abs(seek.fn[seek.t >= 1.0, 0] - 60.0).max() < 0.5

    def period(point: np.ndarray) -> float:
        where = f"[{point[0]:.6f},{point[1]:.6f},0.32]"
        res = _run("ur5_table_seek", "braces.0.placement=fixed", "duration_s=20",
                   "estimator.enabled=false", f"braces.0.initial_m={where}",
                   f"braces.0.target_m={where}")
        return _energy(res, 10.0, 20.0)

    start, at_goal = period(np.array([0.60, 0.02])), period(goal)
    assert at_goal < 0.9 * start, (at_goal, start)
    for d in ((0.01, 0.0), (-0.01, 0.0), (0.0, 0.01), (0.0, -0.01)):
        assert period(goal + np.array([*d, 0.0])) > at_goal, d


# ------------------------------------------------------------------------------ robustness
@pytest.mark.slow
def test_a_payload_change_mid_run() -> None:
    """0.6 kg, then 1.2 kg lifted over 0.5 s at 60 s: the estimate moves, the search starts
    again, and the target settles within 0.03 m of the 1.2 kg optimum."""
    res = _run("seek_case_a", "payload_kg=0",
               "payload_schedule=[[0,0.6],[60,0.6],[60.5,1.2]]")
    before = res.brace_target[(res.t > 30) & (res.t < 60), 0, 1]
    after = res.brace_target[res.t >= 90, 0, 1]
    assert np.abs(before - optimum(0.6)).max() <= 0.03
    assert np.abs(after - optimum(1.2)).max() <= 0.03
    assert any(60 < p["t_s"] < 62 and p["radius_m"] > 0.05 for p in res.plans)


@pytest.mark.slow
def test_noisy_current_sensors() -> None:
    """0.5 A rms on every current sensor (about a tenth of the currents): the estimate ripples
    (7 g std against 2 g), the target stays within 0.03 m of the optimum and the energy within
    1 % of the noise-free seek (the seek reads no voltage: it commands them)."""
    clean = _run("seek_case_a", "duration_s=60")
    noisy = _run("seek_case_a", "duration_s=60", "sensors.current_noise_A=0.5")
    last = noisy.t >= 30.0
    assert np.abs(noisy.brace_target[last, 0, 1] - optimum(0.6)).max() <= 0.03
    assert noisy.payload_est_kg[last].std() > 2 * clean.payload_est_kg[last].std()
    assert _energy(noisy, 30, 60) == pytest.approx(_energy(clean, 30, 60), rel=0.01)


@pytest.mark.slow
def test_a_friction_coefficient_the_controller_does_not_know() -> None:
    """The floor has K = 0.3, the controller believes 0.1 (its Eq. 19 and its predictions):
    the target still settles within 0.03 m of the optimum of the real system (`bracing
    optimize` with the same mismatch); what suffers is the force control (Eq. 1's A is
    wrong: f_n 6 N off f_nd), not the seek."""
    sets = ("braces.0.friction_K=0.3", "braces.0.controller_friction_K=0.1")
    res = _run("seek_case_a", *sets)
    target = res.brace_target[res.t >= 90, 0, 1]
    assert np.abs(target - optimum(0.6, *sets)).max() <= 0.03
    assert np.abs(res.fn[res.t >= 1.0, 0] - 30.0).max() > 3.0   # the controller is wrong


# ------------------------------------------------------------------------ fields and errors
def test_the_target_and_the_goal_are_timeseries_columns(tmp_path: Any) -> None:
    from bracing.io import write_run

    res = _run("seek_case_a", "duration_s=3")
    write_run(res, tmp_path / "run")
    import pandas as pd

    ts = pd.read_csv(tmp_path / "run" / "timeseries.csv")
    assert {"brace1_target_y", "brace1_goal_y"} <= set(ts.columns)
    assert np.allclose(ts["brace1_target_y"], res.brace_target[:, 0, 1])
    after = ts["t"] > res.plans[0]["t_s"]
    assert np.allclose(ts["brace1_goal_y"][after].iloc[0], res.plans[0]["goal_m"][1])
    assert res.summary()["seek_plans"] == res.plans


@pytest.mark.parametrize("sets, message", [
    (["placement.candidates=4"], r"placement\.candidates: must be odd and >= 3, got 4"),
    (["placement.radius_min_m=0.5"], r"placement\.radius_min_m: must be in \(0, radius_max_m"),
    (["placement.replan_s=0"], r"placement\.replan_s: must be > 0"),
    (["placement.window_periods=0"], r"placement\.window_periods: must be >= 1"),
    (["placement.method=dither"], r"placement\.method"),
    (["sensors.current_noise_A=-1"], r"sensors\.current_noise_A: must be >= 0 A"),
    (["braces.0.controller_friction_K=1.5"], r"controller_friction_K: must be in \[0, 1\)"),
    (["braces.0.axes=[2]"], r"braces\[0\]\.placement: 'seek' needs a direction in the "
                            r"brace's surface"),
])
def test_bad_seek_fields_are_one_line_errors(sets: list[str], message: str) -> None:
    with pytest.raises(BracingError, match=message) as info:
        Simulation(load_scenario("seek_case_a", sets))
    assert "\n" not in str(info.value)


def test_the_cli_refuses_a_bad_seek_field(capfd: pytest.CaptureFixture[str]) -> None:
    from bracing.cli import main

    rc = main(["simulate", "seek_case_a", "--set", "placement.candidates=2", "--json"])
    out, err = capfd.readouterr()
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("bracing: error: placement.candidates")



def test_the_replay_shows_the_moving_target(tmp_path: Any) -> None:
    """The replay of a seek run's folder draws its target b(t): a track whose positions are
    the timeseries' brace1_target columns at the frame times (a fixed brace draws none)."""
    from helpers import clip_tracks, decoded_commands

    from bracing.io import write_run
    from bracing.replay import ReplayRun, root_names, scene_html

    res = _run("seek_case_a", "duration_s=3")
    write_run(res, tmp_path / "seek")
    write_run(_run("seek_case_a", "duration_s=1", "braces.0.placement=fixed"), tmp_path / "fix")
    runs = [ReplayRun.from_output_dir(tmp_path / name) for name in ("seek", "fix")]
    tracks = clip_tracks(decoded_commands(scene_html(runs, fps=10.0)))
    seek_root, fixed_root = root_names(runs)
    got = tracks[f"/meshcat/{seek_root}/brace_target_0"][".position"].reshape(-1, 3)
    frames = np.arange(len(got)) / 10.0
    want = np.stack([np.interp(frames, res.t, res.brace_target[:, 0, a]) for a in range(3)], 1)
    assert len(got) == 31 and np.abs(got - want).max() < 1e-6
    assert got[-1, 1] - got[0, 1] > 0.1                     # it moved out along the floor
    assert f"/meshcat/{fixed_root}/brace_target_0" not in tracks


def test_a_seek_needs_a_circle_target() -> None:
    """The seek scores its predictions over whole circle periods: a waypoint path has none, and
    a seek on it is refused in one line naming the field."""
    from bracing.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"braces\[0\]\.placement: 'seek' .* 'waypoints'"):
        Simulation(load_scenario("ur5_table_square", ["braces.0.placement=seek"])).problem()
