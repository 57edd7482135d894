"""With the default ``limits = "report"`` the breaches reach the terminal: one stderr line per
joint and kind of limit, with the count, the worst value and its unit (m for a prismatic joint)
(issue 15, item 12).

The counts and worst values are recomputed here from the run's ``timeseries.csv`` (the samples
as written, with numpy), and the limits typed from the URDF written in tests/own_arms.py.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from own_arms import telescope_arm_urdf

EXE = Path(sys.executable).with_name("bracing")
ARM = ["--robot", "tele.urdf", "--brace", "elbow", "--hand", "tool"]
SLIDE_LO, SLIDE_HI = 0.0, 0.3        # [m], the URDF's prismatic limits
SHOULDER_EFFORT = 5.0                # [N·m], low on purpose
KM = 3.0 * 0.2                       # joint torque constant k Kt [N·m/A] (Sec. 4.1)


def _run(tmp_path: Path, *extra: str, effort: float = SHOULDER_EFFORT
         ) -> tuple[subprocess.CompletedProcess[str], np.ndarray, list[str]]:
    (tmp_path / "tele.urdf").write_text(telescope_arm_urdf(shoulder_effort_Nm=effort))
    proc = subprocess.run([str(EXE), "simulate", "fig4_free", *ARM, "--set", "duration_s=10",
                           "--out", "run", "--quiet", *extra], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    data = np.genfromtxt(tmp_path / "run" / "timeseries.csv", delimiter=",", names=True)
    names = list(data.dtype.names or ())
    return proc, np.column_stack([data[n] for n in names]), names


def _outward(x: np.ndarray, lo: float, hi: float) -> int:
    """Crossings out of [lo, hi] on the samples (a start outside counts once)."""
    up = np.sum((x[1:] > hi) & (x[:-1] <= hi)) + (x[0] > hi)
    down = np.sum((x[1:] < lo) & (x[:-1] >= lo)) + (x[0] < lo)
    return int(up + down)


def test_the_telescoping_arms_free_run_prints_its_breaches(tmp_path: Path) -> None:
    """The slider leaves its 0-0.3 m range (a line in m), the shoulder needs more than its
    5 N·m (a line in N·m), each line's count and worst value as the samples give them
    (before: nothing on stderr)."""
    proc, table, names = _run(tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert all(line.startswith("bracing: warning: joint '") for line in lines), lines
    slide = next(line for line in lines if "'slide' position" in line)
    s = table[:, names.index("q3")]
    assert s.max() > SLIDE_HI + 0.1            # the arm went to 1.009 m of 0.3 m
    n = _outward(s, SLIDE_LO, SLIDE_HI)
    worst = s.max() if s.max() - SLIDE_HI >= SLIDE_LO - s.min() else s.min()
    times = "once" if n == 1 else f"{n} times"
    m = re.search(r"passed its limits? (.*) m (once|\d+ times), worst (\S+) m at t = ", slide)
    assert m, slide
    assert m.group(2) == times and float(m.group(3)) == pytest.approx(worst, rel=1e-3)
    assert "rad" not in slide
    torque = next(line for line in lines if "'shoulder' torque" in line)
    tau = KM * table[:, names.index("i1")]
    n = _outward(tau, -SHOULDER_EFFORT, SHOULDER_EFFORT)
    m = re.search(r"passed its limit ±5 N·m (once|\d+ times), worst (\S+) N·m", torque)
    assert m, torque
    assert m.group(1) == ("once" if n == 1 else f"{n} times")
    assert abs(float(m.group(2))) == pytest.approx(np.abs(tau).max(), rel=1e-3)
    assert len(lines) == len({re.sub(r" passed.*", "", line) for line in lines})  # one each
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    entries = {(e["joint"], e["type"]): e for e in summary["limits"]["breaches"]}
    assert entries[("slide", "joint_limit")]["unit"] == "m"
    assert entries[("shoulder", "effort_limit")]["unit"] == "N·m"
    assert {e["unit"] for e in summary["events"] if e.get("joint") == "slide"} == {"m"}


def test_a_stop_at_a_prismatic_limit_says_metres(tmp_path: Path) -> None:
    """limits = "stop" (the shoulder's effort limit the URDF's 80 N·m, so the slider's range
    is the first limit passed): no summary lines, the stop reason in m (before: "rad")."""
    proc, _, _ = _run(tmp_path, "--set", "limits=stop", effort=80.0)
    assert proc.returncode == 3
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bracing: run stopped early: joint_limit: "
                                                   "joint 'slide' position ")
    assert re.search(r"position -?[\d.e-]+ m passed its limit (0|0.3) m at t = ", lines[0]), \
        lines[0]


def test_a_run_within_its_limits_prints_nothing(tmp_path: Path) -> None:
    proc = subprocess.run([str(EXE), "simulate", "fig4_braced", "--set", "duration_s=2",
                           "--quiet"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0 and proc.stderr == ""
