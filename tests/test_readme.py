"""Every example of the README runs as written (issue "Trust at first contact": "the README's
examples are all run by a test, so none can rot again").

The commands of the README's ``bash`` blocks run in order, in a fresh folder (the user's working
folder, without the checkout's ``maps/``: packaged maps are found by name; ``my_arm.urdf`` is a
URDF with other frame names and no payload frame, as the README's own-URDF lines assume), with
``.venv/bin/bracing`` the installed command; ``make reproduce`` runs as the command it stands
for. ``--serve`` is started, its URL read and stopped with Ctrl-C. The ``python`` block runs
last, in the same folder.
"""

from __future__ import annotations

import json
import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from bracing.arms import planar_arm_urdf

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
EXE = Path(sys.executable).with_name("bracing")


def blocks(kind: str) -> list[str]:
    return re.findall(rf"```{kind}\n(.*?)```", README.read_text(), flags=re.S)


def commands() -> list[list[str]]:
    out = []
    for block in blocks("bash"):
        for line in block.splitlines():
            argv = shlex.split(line, comments=True)
            if argv:
                out.append(argv)
    return out


def _my_arm(path: Path) -> None:
    xml = planar_arm_urdf().replace('"elbow"', '"my_elbow"').replace('"hand"', '"my_tool"')
    start = xml.index('  <link name="payload">')
    end = xml.index("</joint>", xml.index('<joint name="payload_joint"')) + len("</joint>")
    path.write_text(xml[:start] + xml[end:])


def test_the_readme_has_its_two_commands_first() -> None:
    first = blocks("bash")[0].splitlines()
    assert first[0].startswith("make reproduce") and first[1].startswith("make test")
    dry = subprocess.run(["make", "-n", "-C", str(REPO), "reproduce"], capture_output=True,
                         text=True)
    assert "bracing reproduce --out results" in dry.stdout


@pytest.mark.slow
def test_every_readme_example_runs_as_written(tmp_path: Path) -> None:
    _my_arm(tmp_path / "my_arm.urdf")
    ran = 0
    printed: dict[str, str] = {}   # a command's line -> its stdout
    for argv in commands():
        if argv[0] == "make":
            if argv[1] == "test":     # this suite
                continue
            argv = [str(EXE), "reproduce", "--out", "results", "--no-progress"]
        assert argv[0] == ".venv/bin/bracing" or argv[0].endswith("bracing"), argv
        argv = [str(EXE), *argv[1:]]
        if "--serve" in argv:
            _serve(argv, tmp_path)
        else:
            proc = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True,
                                  timeout=900)
            assert proc.returncode == 0, (argv, proc.stderr[-2000:])
            assert "Traceback" not in proc.stderr
            printed[" ".join(argv[1:])] = proc.stdout
        ran += 1
    assert ran >= 20
    assert (tmp_path / "results" / "report.md").is_file()
    _figures_are_this_runs(tmp_path / "results", printed)
    code = blocks("python")[0]
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def _serve(argv: list[str], cwd: Path) -> None:
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = ""
        for line in proc.stdout:   # type: ignore[union-attr]
            if "http://" in line:
                break
        assert "http://127.0.0.1:" in line, line
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 130  # "130 interrupted", as the README says
    finally:
        if proc.poll() is None:
            proc.kill()


def _section(title: str) -> str:
    text = README.read_text()
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end]


def _optimized(printed: dict[str, str], scenario: str, key: str) -> dict:  # type: ignore[type-arg]
    line = next(k for k in printed if k.startswith(f"optimize {scenario} --vary {key}")
                and "--json" in k and "pareto" not in k)
    return json.loads(printed[line])  # type: ignore[no-any-return]


def _figures_are_this_runs(results: Path, printed: dict[str, str]) -> None:
    """The README's figures are the ones this code prints: every row of "Results against the
    paper" is the report's row of the same quantity, and each number of "Beyond the paper" is
    one of results.json or of the README's optimize examples, as the README formats it."""
    report = (results / "report.md").read_text()
    ours = {}
    for line in report.splitlines():   # | Quantity | Paper | Ours | Difference | ... |
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) >= 3:
            ours[cells[0]] = cells[2]
    rows = 0
    for line in _section("Results against the paper").splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 4 and cells[0] not in ("quantity", "---"):
            assert ours.get(cells[0]) == cells[2], (cells[0], cells[2], ours.get(cells[0]))
            rows += 1
    assert rows >= 40
    data = json.loads((results / "results.json").read_text())
    ran = sum(r["status"] == "ok" for r in data["sweep_grid"])
    assert f"{ran} of {len(data['sweep_grid'])} sweep points ran" in README.read_text()

    beyond = _section("Beyond the paper")
    fair, online = data["beyond"]["fair_baseline"], data["beyond"]["online"]
    want = []
    for arm in ("planar4r", "ur5"):
        want += [f"{fair[arm][run]['energy_J']:,.0f} J" for run in ("braced", "free", "free_gc")]
        want.append(f"{fair[arm]['braced_over_free_gc']:.3f}**")   # ... = 0.093** and **0.039**
    want += [f"({fair['planar4r']['braced_over_free']:.3f} against",
             f"RMS {1e3 * fair['planar4r']['free_gc']['rms_hand_error_m']:.0f} mm",
             f"braced arm's {1e3 * fair['planar4r']['braced']['rms_hand_error_m']:.0f} mm"]
    want += [f"{online['energy_J'][run]:,.0f} J" for run in ("online", "fixed_0.65", "fixed_0.40")]
    want += [f"**{100 * online['saving_vs_best_fixed']:.1f} % saving**",
             f"within {100 * online['estimate_relative_error_from_2s_after_pickup']:.1f} %",
             f"<= {online['max_fn_error_after_1s_N']:.2f} N"]
    seek = data["beyond"]["seek"]
    for case in ("0.6 kg from 0.40 m", "1.2 kg from 0.40 m"):
        c = seek["cases"][case]
        want += [f"{c['final_target_m']:.4f} m", f"({c['optimum_m']:.4f} m)" if case[0] == "1"
                 else f"{c['optimum_m']:.4f} m)", f"{c['energy_last_30s_J']:,.0f} J against "
                 f"{c['fixed_energy_last_30s_J']:,.0f} J"]
    want += [f"the seek: {online['energy_J']['seek']:,.0f} J",
             f"**{100 * seek['pickup_saving_vs_best_fixed']:.1f} % below the better fixed brace**",
             f"the map is {100 * (seek['pickup_over_map'] - 1):.1f} % better"]
    cell = _optimized(printed, "fig16_base", "braces.0.target_m.0")
    want += [f"{next(iter(cell['best'].values())):.4f} m",
             f"E* {cell['objective_value']:,.0f} J in {cell['evaluations']} runs"]
    grid = min((r for r in data["sweep_grid"] if r["status"] == "ok" and r["yc_m"] == 0.9
                and r["payload_kg"] == 0.4), key=lambda r: r["E_star_J"])
    want.append(f"(the 5 cm grid: {grid['yd2_m']:.2f} m, {grid['E_star_J']:,.0f} J)")
    fnd = _optimized(printed, "ur5_table_braced", "braces.0.fn_desired_N")
    want.append(f"{fnd['best']['braces.0.fn_desired_N']:.1f} N in {fnd['evaluations']} runs")
    missing = [w for w in want if w not in beyond]
    assert not missing, missing
