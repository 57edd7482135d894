"""What a scenario gives and a run would ignore or misread is said (issue 15, item 11):
``braces.N.initial_m`` and ``hand.initial_m`` that disagree with ``initial_q_rad`` (a warning
that the run starts at ``initial_q_rad``), ``fn_desired_N <= 0`` (refused in one line: the brace
force must push), and overrides given as one string (one override, not its characters).

(The brace map's clamping is another engineer's part of the item.)
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import bracing
from bracing.errors import ScenarioError
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

EXE = Path(sys.executable).with_name("bracing")


def _bracing(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def q0() -> list[float]:
    """The paper's start, as the inverse kinematics places it (elbow (0.4, 0), hand (0.9, 0.5))."""
    return [float(x) for x in Simulation(load_scenario("fig4_braced")).q0]


def test_initial_points_that_disagree_with_initial_q_rad_are_warned_of(
        q0: list[float], tmp_path: Path) -> None:
    """The run starts at initial_q_rad (read back from its time series), and stderr says, one
    line per field, how far each given point is from where that pose puts it (before: nothing
    said; the points were ignored)."""
    proc = _bracing("simulate", "fig4_braced", "--set", f"initial_q_rad={json.dumps(q0)}",
                    "--set", "braces.0.initial_m=[0.5,0.0]", "--set", "hand.initial_m=[0.9,0.6]",
                    "--set", "duration_s=0.5", "--out", "run", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2, lines
    brace, hand = lines
    assert brace.startswith("bracing: warning: braces[0].initial_m [0.5, 0.0] is 0.1 m from "
                            "brace point 'elbow' at initial_q_rad ([0.4, 0.0])")
    assert hand.startswith("bracing: warning: hand.initial_m [0.9, 0.6] is 0.1 m from the hand "
                           "at initial_q_rad ([0.9, 0.5])")
    assert all("the run starts at initial_q_rad" in line for line in lines)
    with open(tmp_path / "run" / "timeseries.csv") as fh:
        row = next(csv.DictReader(fh))
    assert np.allclose([float(row[f"q{j}"]) for j in range(1, 5)], q0, atol=1e-12)


def test_initial_points_that_agree_are_not_warned_of(q0: list[float]) -> None:
    """The scenario's own points at the IK's pose: no warning (to the IK's 1e-6 m)."""
    sc = load_scenario("fig4_braced", [f"initial_q_rad={json.dumps(q0)}"])
    assert Simulation(sc).warnings == ()


def test_the_library_warns_with_the_same_lines(q0: list[float]) -> None:
    sc = load_scenario("fig4_braced", [f"initial_q_rad={json.dumps(q0)}", "duration_s=0.2",
                                       "hand.initial_m=[1.0,0.5]"])
    with pytest.warns(bracing.errors.BracingWarning, match=r"hand.initial_m \[1.0, 0.5\] is "
                                                           r"0.1 m from the hand"):
        bracing.simulate(sc)


@pytest.mark.parametrize("fnd", ["0", "-5"])
def test_a_brace_force_that_does_not_push_is_refused(fnd: str) -> None:
    """f_nd <= 0 N: one line naming the field (before: the run started and lifted off, exit 3);
    a free run, which has no brace force, still runs."""
    proc = _bracing("simulate", "fig4_braced", "--set", f"braces.0.fn_desired_N={fnd}",
                    "--set", "duration_s=1")
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith(f"bracing: error: braces[0].fn_desired_N: must be > 0 N, got {fnd}")
    assert "pushes on the surface" in err
    free = _bracing("simulate", "fig4_free", "--set", f"braces.0.fn_desired_N={fnd}", "--set",
                    "duration_s=1", "--quiet")
    assert free.returncode == 0, free.stderr


def test_overrides_given_as_one_string_are_one_override() -> None:
    """``load_scenario("fig4_braced", "payload_kg=0.4")`` (before: its characters were read as
    overrides, "--set p: must be KEY=VALUE"); a list still works; an item that is not a string
    is refused in one line."""
    assert load_scenario("fig4_braced", "payload_kg=0.4").payload_kg == 0.4
    assert load_scenario("fig4_braced", ["payload_kg=0.4"]).payload_kg == 0.4
    sc = load_scenario("fig4_braced")
    assert sc.with_overrides("duration_s=2").duration_s == 2.0
    with pytest.raises(ScenarioError, match=r"^overrides: each must be a 'KEY=VALUE' string, "
                                            r"got 0.4$"):
        load_scenario("fig4_braced", ["payload_kg=0.4", 0.4])  # type: ignore[list-item]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_scenario("fig4_braced", "payload_kg=0.4")
