"""The paper's claims, checked as claims on reduced settings (``bracing reproduce --quick``):
not our own numbers replayed, but the statements of Sec. 4 as inequalities."""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

import pytest

from bracing.cli import main


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("reproduce") / "results"
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out, json.loads((out / "results.json").read_text())


@pytest.mark.slow
def test_bracing_cuts_the_energy_of_the_fig4_pair_by_more_than_5x(quick: tuple[Path, dict]
                                                                    ) -> None:
    energy = quick[1]["energy"]
    assert energy["braced_J"] > 0 and energy["free_J"] > 0
    assert energy["free_J"] > 5 * energy["braced_J"], energy


@pytest.mark.slow
def test_braced_tracking_beats_every_free_gain_set(quick: tuple[Path, dict]) -> None:
    rows = {r["run"]: r for r in quick[1]["convergence"]}
    assert set(rows) == {"braced", "free_a", "free_b", "free_c"}
    for name in ("free_a", "free_b", "free_c"):
        assert rows["braced"]["rms_hand_error_m"] < rows[name]["rms_hand_error_m"], name
        assert (rows["braced"]["max_hand_error_after_3s_m"]
                < rows[name]["max_hand_error_after_3s_m"]), name


@pytest.mark.slow
def test_braced_runs_from_different_starts_converge_closer_than_free(quick: tuple[Path, dict]
                                                                     ) -> None:
    rows = {r["run"]: r for r in quick[1]["convergence"]}
    for name in ("free_a", "free_b", "free_c"):
        assert rows["braced"]["max_eij_after_3s_m"] < rows[name]["max_eij_after_3s_m"], name


@pytest.mark.slow
def test_optimal_brace_moves_towards_the_circle_and_energy_grows_with_payload(
        quick: tuple[Path, dict]) -> None:
    table = sorted(quick[1]["sweep"], key=lambda r: r["payload_kg"])
    assert len(table) >= 3 and all(r["E_min_J"] is not None for r in table)
    S = [r["S_opt_m"] for r in table]
    E = [r["E_min_J"] for r in table]
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(S)), S     # S does not increase
    assert all(b > a for a, b in itertools.pairwise(E)), E         # the minimum energy grows


@pytest.mark.slow
def test_reproduce_writes_figures_results_report_and_replay(quick: tuple[Path, dict]) -> None:
    out, results = quick
    for key in ("energy", "convergence", "sweep", "sweep_grid", "settings", "assumptions"):
        assert key in results
    for key in ("braced_J", "free_J", "ratio"):
        assert isinstance(results["energy"][key], float)
    for row in results["convergence"]:
        assert {"run", "kp", "kd", "max_eij_after_3s_m", "max_e12_after_3s_m"} <= set(row)
    for row in results["sweep"]:
        assert {"center", "payload_kg", "yd2_opt_m", "S_opt_m", "E_min_J"} <= set(row)
    assert all("status" in r and "reason" in r for r in results["sweep_grid"])
    pngs = sorted(p.name for p in out.glob("*.png"))
    for fig in ("fig03", "fig04", "fig05", "fig06", "fig07", "fig08", "fig09", "fig10",
                "fig11_13", "fig14_15", "fig16"):
        assert any(p.startswith(fig) for p in pngs), (fig, pngs)
    report = (out / "report.md").read_text()
    assert "| quantity |" in report.lower() or "quantity" in report.lower()
    assert "replay_start1.html" in report and (out / "replay_start1.html").stat().st_size > 1e5
    # every local link of the report opens a file of the report's folder (whatever the cwd)
    links = re.findall(r"\]\(([^)#]+)\)", report)
    local = [k for k in links if not k.startswith(("http:", "https:"))]
    assert "replay_start1.html" in local
    assert all((out / k).resolve().is_file() for k in local), local
    assert not list(out.parent.glob(".results.*")), "temporary folders left behind"


@pytest.mark.slow
def test_the_report_has_the_section_beyond_the_paper_from_this_run(
        quick: tuple[Path, dict]) -> None:
    """The fair-baseline ratios and the online saving in report.md are the numbers of this run's
    results.json, recomputed here from its energies; the figures were drawn by this run."""
    out, results = quick
    report = (out / "report.md").read_text()
    assert "## Beyond the paper" in report
    beyond = results["beyond"]
    for arm in ("planar4r", "ur5"):
        row = beyond["fair_baseline"][arm]
        ratio = row["braced"]["energy_J"] / row["free_gc"]["energy_J"]
        assert ratio == pytest.approx(row["braced_over_free_gc"], rel=1e-12)
        assert f"| {arm} | **braced / free + g(q)** |  | {ratio:.4g} |" in report
        assert row["free_gc"]["max_hand_error_after_3s_m"] < row["free"][
            "max_hand_error_after_3s_m"]
    online = beyond["online"]
    e = online["energy_J"]
    saving = 1 - e["online"] / min(e["fixed_0.40"], e["fixed_0.65"])
    assert saving == pytest.approx(online["saving_vs_best_fixed"], rel=1e-12)
    assert f"{100 * saving:.4g} %" in report
    start = (out / "results.json").stat().st_mtime - results["settings"]["wall_times_s"][
        "total_s"] - 5.0
    for name in ("beyond_fair_baseline.png", "beyond_online_bracing.png"):
        assert f"]({name})" in report and (out / name).stat().st_mtime >= start
