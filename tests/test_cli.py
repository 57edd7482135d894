"""The command line a new user meets: ``--help``, ``--version``, ``bracing scenarios``, and the
exit statuses of ``bracing simulate`` (0 done, 2 bad input and nothing written, 3 stopped early
with the outputs written, 130 interrupted, 141 stdout closed by its reader).

Most cases run the installed ``bracing`` executable in its own process (the entry point's exit
status is what a shell sees); the rest run ``bracing.cli.main`` in-process with the file
descriptors captured.
"""

from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
from helpers import check_one_line_error, run_cli

import bracing
import bracing.commands.simulate as simulate_command
from bracing.cli import COMMANDS, ExitStatus
from bracing.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent
EXE = Path(sys.executable).parent / "bracing"
OUTPUTS = {"timeseries.csv", "summary.json", "scenario.json", "bracing-manifest.json"}
HEAVY = ("pinocchio", "numpy", "scipy", "meshcat", "matplotlib", "dask", "bracing._native")


def bracing_exe(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *argv], capture_output=True, text=True, timeout=180,
                          cwd=cwd)


def exit_status_rows(text: str) -> dict[int, str]:
    """The ``exit status:`` block of a help text as {status: first line of its meaning}."""
    block = text.split("exit status:", 1)[1]
    rows = {}
    for line in block.splitlines()[1:]:
        if not line.strip():
            break
        m = re.match(r"\s+(\d+)\s+(.*)", line)
        if m:
            rows[int(m.group(1))] = m.group(2)
    return rows


def modules_imported_by(argv: list[str]) -> set[str]:
    """The heavy modules a fresh interpreter has imported after ``bracing ARGV``."""
    code = ("import json, sys\nfrom bracing.cli import main\ntry:\n    main(sys.argv[1:])\n"
            "except SystemExit:\n    pass\n"
            f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    proc = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


# ------------------------------------------------------------------------------------ help
def test_top_level_help_speaks_to_users() -> None:
    proc = bracing_exe("--help")
    assert proc.returncode == 0 and proc.stderr == ""
    text = proc.stdout
    for developer_note in ("No physics", "register(", "run(args)", "bracing.commands"):
        assert developer_note not in text, developer_note
    assert "brace" in text.split("options:")[0]          # what bracing does, first
    # every command on one line with its help
    for name in COMMANDS:
        line = next((ln for ln in text.splitlines() if ln.strip().startswith(name + " ")), None)
        assert line is not None and len(line.split()) > 2, f"{name} is not listed with a help"
    # the exit statuses, exactly those the code returns
    rows = exit_status_rows(text)
    assert set(rows) == {s.value for s in ExitStatus}
    assert "success" in rows[0] and "bad input" in rows[2] and "stopped early" in rows[3]
    # where to start: the README's two commands
    readme = (REPO / "README.md").read_text()
    for command in ("make reproduce", "make test"):
        assert command in readme and command in text


@pytest.mark.parametrize("command", ["simulate", "reproduce"])
def test_command_help_lists_the_exit_statuses(command: str) -> None:
    proc = bracing_exe(command, "--help")
    assert proc.returncode == 0
    assert set(exit_status_rows(proc.stdout)) == {s.value for s in ExitStatus}


def test_no_command_is_one_error_line() -> None:
    proc = bracing_exe()
    assert proc.returncode == ExitStatus.USER_ERROR
    assert proc.stderr.startswith("bracing: error: ") and len(proc.stderr.splitlines()) == 1


# --------------------------------------------------------------------------------- version
def test_version_is_the_installed_distribution() -> None:
    proc = bracing_exe("--version")
    assert proc.returncode == 0
    assert proc.stdout == f"bracing {bracing.__version__}\n"
    # an independent route: the version the installer recorded from pyproject.toml
    assert bracing.__version__ == importlib.metadata.version("bracing")


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["scenarios"]])
def test_fast_commands_import_no_simulator(argv: list[str]) -> None:
    """--version, --help and the scenario list must not wait for pinocchio and numpy."""
    assert modules_imported_by(argv) == set()


# ------------------------------------------------------------------------------- scenarios
def test_scenarios_lists_every_file_with_its_description(capfd: pytest.CaptureFixture[str]
                                                         ) -> None:
    files = sorted((REPO / "scenarios").glob("*.toml"))
    assert len(files) >= 5
    rc, out, _ = run_cli(["scenarios", "--json"], capfd)
    assert rc == 0
    listed = json.loads(out)
    assert [e["name"] for e in listed] == [f.stem for f in files]
    for entry in listed:      # against the scenario loader, a second route to the field
        assert entry["error"] == ""
        assert entry["description"] == load_scenario(entry["name"]).description != ""
    rc, out, _ = run_cli(["scenarios"], capfd)
    assert rc == 0
    for entry in listed:
        assert re.search(rf"^{entry['name']}\s+{re.escape(entry['description'])}$", out, re.M)


def test_scenarios_names_an_unreadable_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capfd: pytest.CaptureFixture[str]) -> None:
    import bracing.commands.scenarios as scenarios_command

    monkeypatch.setattr(scenarios_command, "scenario_dir", lambda: tmp_path)
    rc, _, err = run_cli(["scenarios"], capfd)          # an empty folder: one error line
    assert rc == ExitStatus.USER_ERROR and err.startswith("bracing: error: scenarios: ")
    (tmp_path / "good.toml").write_text('description = "fine"\n')
    (tmp_path / "broken.toml").write_text('description = "unterminated\n')
    rc, out, _ = run_cli(["scenarios"], capfd)
    assert rc == 0
    assert re.search(r"^broken\s+\(unreadable: does not parse: ", out, re.M)
    assert re.search(r"^good\s+fine$", out, re.M)
    with pytest.raises(tomllib.TOMLDecodeError):        # the reason is the parser's own
        tomllib.loads((tmp_path / "broken.toml").read_text())


# ---------------------------------------------------------------------- exit statuses: 3, 2
def test_a_run_that_stops_early_exits_3_with_its_outputs(tmp_path: Path) -> None:
    """lift_off_fast_circle with lift_off = "stop": the elbow lifts off at 1.57 s."""
    out = tmp_path / "stop"
    proc = bracing_exe("simulate", "lift_off_fast_circle", "--set", 'lift_off="stop"',
                       "--out", str(out), "--quiet")
    assert proc.returncode == ExitStatus.STOPPED_EARLY, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines()
             if not ln.startswith("bracing: warning: the native core")]
    assert len(lines) == 1 and lines[0].startswith("bracing: run stopped early: lift-off"), lines
    assert {p.name for p in out.iterdir()} == OUTPUTS
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop_reason"] == "lift_off"
    assert summary["stop_message"] in lines[0]
    assert 1.5 < summary["sim_time_s"] < 1.6          # stopped, not the scenario's 10 s
    t = [float(row.split(",", 1)[0]) for row in
         (out / "timeseries.csv").read_text().splitlines()[1:]]
    assert t[-1] == pytest.approx(summary["sim_time_s"])
    assert json.loads((out / "scenario.json").read_text())["lift_off"] == "stop"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_the_same_run_ended_before_the_lift_off_exits_0(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """The control of the test above: 1 s of the same scenario completes."""
    out = tmp_path / "done"
    rc, _, err = run_cli(["simulate", "lift_off_fast_circle", "--set", 'lift_off="stop"',
                          "--set", "duration_s=1.0", "--out", str(out), "--quiet"], capfd)
    assert rc == ExitStatus.OK, err
    assert err == ""
    assert json.loads((out / "summary.json").read_text())["stop_reason"] is None


def test_an_unreachable_circle_exits_2_and_writes_nothing(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """A 20 m circle is out of every arm's reach: refused before simulating (it used to run,
    stop at 0.0074 s with 0 J and exit 0)."""
    out = tmp_path / "out"
    rc, stdout, err = run_cli(["simulate", "fig4_braced", "--set", "target.radius_m=20",
                               "--out", str(out), "--quiet"], capfd)
    check_one_line_error(rc, stdout, err, ["target"], out)


# ----------------------------------------------------------------------------------- --out
def test_out_refuses_a_folder_it_would_wipe(tmp_path: Path, capfd: pytest.CaptureFixture[str]
                                            ) -> None:
    """An existing --out folder is replaced whole: only an earlier run's folder may be."""
    precious = tmp_path / "thesis"
    precious.mkdir()
    (precious / "chapter1.tex").write_text("keep me")
    short = ["--set", "duration_s=0.05", "--quiet"]
    rc, _, err = run_cli(["simulate", "fig4_braced", "--out", str(precious), *short], capfd)
    assert rc == ExitStatus.USER_ERROR and err.startswith("bracing: error: --out: ")
    assert (precious / "chapter1.tex").read_text() == "keep me"
    # an earlier run's folder is replaced by the new run
    run_dir = tmp_path / "run"
    for payload in ("0.0", "0.3"):
        rc, _, err = run_cli(["simulate", "fig4_braced", "--out", str(run_dir), *short,
                              "--set", f"payload_kg={payload}"], capfd)
        assert rc == ExitStatus.OK, err
        assert json.loads((run_dir / "summary.json").read_text())["payload_kg"] == float(payload)
    assert {p.name for p in tmp_path.iterdir()} == {"thesis", "run"}   # no temporary folder


def test_out_refuses_the_current_folder(tmp_path: Path) -> None:
    (tmp_path / "summary.json").write_text("{}")      # even one that looks like a run
    proc = bracing_exe("simulate", "fig4_braced", "--out", ".", "--quiet", "--set",
                       "duration_s=0.05", cwd=tmp_path)
    assert proc.returncode == ExitStatus.USER_ERROR
    assert proc.stderr.startswith("bracing: error: --out: '.' is the current folder")
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_summary_is_strict_json(capfd: pytest.CaptureFixture[str]) -> None:
    """A 0.1 s run has no "after 3 s" bound: null, not NaN (which only Python reads)."""
    rc, out, _ = run_cli(["simulate", "fig4_braced", "--set", "duration_s=0.1", "--json"], capfd)
    assert rc == 0

    def refuse(name: str) -> Any:
        raise AssertionError(f"{name} in the summary")

    summary = json.loads(out, parse_constant=refuse)
    assert summary["max_hand_error_after_3s_m"] is None and summary["energy_J"] > 0


# ---------------------------------------------------------------------------------- Ctrl-C
def test_ctrl_c_during_a_run_exits_130_and_writes_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    """Ctrl-C arrives in the middle of the integration (at the progress line's first update
    after 0.05 s of simulated time)."""
    class InterruptingProgress:
        def __init__(self, label: str, total: float) -> None:
            self.total = total

        def update(self, t: float) -> None:
            if t > 0.05:
                raise KeyboardInterrupt

        def close(self) -> None:
            raise AssertionError("the run was not interrupted")

    monkeypatch.setattr(simulate_command, "ProgressLine", InterruptingProgress)
    out = tmp_path / "out"
    rc, stdout, err = run_cli(["simulate", "fig4_braced", "--out", str(out)], capfd)
    assert rc == ExitStatus.INTERRUPTED
    assert err.strip() == "bracing: interrupted" and stdout == ""
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------- exit status: 141
def test_a_closed_stdout_ends_quietly_with_141() -> None:
    """``bracing simulate ... --json | head -1``: the reader is gone before the summary is
    written; the command ends like ``cat`` does (128 + SIGPIPE), with no traceback."""
    proc = subprocess.Popen(
        [str(EXE), "simulate", "fig4_braced", "--engine", "python", "--set", "duration_s=0.2",
         "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()                        # before the process (0.5 s to start) writes
    err = proc.stderr.read()
    assert proc.wait(timeout=180) == ExitStatus.BROKEN_PIPE, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
