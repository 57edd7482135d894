"""The reproduction report: every number the paper's Sec. 4 quotes next to ours, and the figures.

:func:`comparison_rows` builds the table "paper vs this run" from the ``results.json`` dict that
``bracing reproduce`` writes; :func:`write_report` renders it, with the figures of
:mod:`bracing.plots`, the points of the sweep that did not run and a link to the replay, as
``report.md``.

The ``results`` dict (every piece optional; a quick run may skip some):

=================  =========================================================================
key                content
=================  =========================================================================
``energy``         :meth:`bracing.experiments.energy.EnergyExperiment.results`
``convergence``    :meth:`bracing.experiments.tracking.TrackingExperiment.convergence_rows`
``sweep``          optimum table rows ``{center, payload_kg, yd2_opt_m, S_opt_m, E_min_J}``
``sweep_grid``     every sweep row (``key, yd2_m, yc_m, zc_m, payload_kg, status, reason,
                   E_star_J, ...``)
``settings``       quick or full, durations, wall times
``assumptions``    the decisions taken where the paper is silent
=================  =========================================================================
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from bracing.paper import CENTERS
from bracing.paper import ENERGY as ENERGY_PAPER
from bracing.paper import OPTIMUM as OPTIMUM_PAPER
from bracing.paper import TRACKING as TRACKING_PAPER

#: columns of :func:`comparison_rows`, in the order of the markdown table
COLUMNS = ("quantity", "paper", "ours", "difference", "relative_difference", "unit", "note")
#: free gain sets of Fig. 9 whose convergence rows are expected
FREE_RUNS = ("free_a", "free_b", "free_c")
NOT_RUN = "not in this run's results"


# ------------------------------------------------------------------------------------ values
def _value(x: Any) -> tuple[float | None, str]:
    """(a finite float or None, why it is None)."""
    if x is None:
        return None, NOT_RUN
    if isinstance(x, bool):
        return float(x), ""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None, f"not a number: {x!r}"
    if math.isnan(v):
        return None, "undefined (NaN): the run ended before the time window"
    if math.isinf(v):
        return None, "never within the run"
    return v, ""


def _row(quantity: str, paper: float | None, ours: Any, unit: str,
         note: str = "") -> dict[str, Any]:
    """One comparison row; ``difference`` = ours - paper, ``relative_difference`` = ours/paper - 1
    (None when the paper's value is 0 or either value is missing)."""
    val, why = _value(ours)
    notes = [n for n in (note, why if val is None else "") if n]
    diff = val - paper if val is not None and paper is not None else None
    rel = val / paper - 1.0 if val is not None and paper not in (None, 0.0) else None
    return {"quantity": quantity, "paper": paper, "ours": val, "difference": diff,
            "relative_difference": rel, "unit": unit, "note": "; ".join(notes)}


def _get(d: Any, *path: Any) -> Any:
    for p in path:
        if isinstance(d, Mapping):
            d = d.get(p)
        elif isinstance(d, Sequence) and not isinstance(d, str) and isinstance(p, int):
            d = d[p] if -len(d) <= p < len(d) else None
        else:
            return None
        if d is None:
            return None
    return d


def _center_name(center: Any) -> str | None:
    try:
        yc, zc = (float(c) for c in center)
    except (TypeError, ValueError):
        return None
    for name, (y, z) in CENTERS.items():
        if abs(y - yc) < 1e-6 and abs(z - zc) < 1e-6:
            return name
    return None


def _same(a: Any, b: float) -> bool:
    try:
        return abs(float(a) - b) < 1e-6
    except (TypeError, ValueError):
        return False


# ---------------------------------------------------------------------------------- the table
def _energy_rows(energy: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    note = "" if energy else "energy experiment not run"
    return [
        _row("E(T) braced / E(T) free (Fig. 4; paper T = 30 s)", ENERGY_PAPER["energy_ratio"],
             _get(energy, "ratio"), "-", note or "paper: 'reduced by one tenth'"),
        _row("mean |i_1| braced / free (Fig. 5a, 6a)", ENERGY_PAPER["i1_ratio"],
             _get(energy, "mean_abs_current_ratio", 0), "-",
             note or "ratio of the means of |i_1| over 0-T; paper: 'about one tenth'"),
        _row("mean |v_1| braced / free (Fig. 5b, 6b)", ENERGY_PAPER["v1_ratio"],
             _get(energy, "mean_abs_voltage_ratio", 0), "-",
             note or "ratio of the means of |v_1| over 0-T; paper: 'about one seventh'"),
    ]


def _convergence_rows(conv: Iterable[Mapping[str, Any]] | None) -> list[dict[str, Any]]:
    by_run = {str(r.get("run")): r for r in (conv or [])}
    after = TRACKING_PAPER["after_s"]
    fb, bb = TRACKING_PAPER["free_bound_m"], TRACKING_PAPER["braced_bound_m"]
    rows = []
    free_names = list(FREE_RUNS) + sorted(
        n for n in by_run if n.startswith("free") and n not in FREE_RUNS)
    for name in free_names:
        r = by_run.get(name)
        missing = "" if r is not None else f"run set '{name}' not run"
        tag = name.replace("free_", "")
        gains = (f"K_p = {r.get('kp'):g} N/m, K_d = {r.get('kd'):g} N·s/m; "
                 if r is not None and r.get("kp") is not None and r.get("kd") is not None
                 else "")
        rows += [
            _row(f"max e_ij after {after:g} s, free ({tag}) (Fig. 11, reading e_ij of Eq. 33)",
                 fb, _get(r, "max_eij_after_3s_m"), "m",
                 missing or f"{gains}max over all pairs of starts"),
            _row(f"time from which e_ij < {fb:g} m, free ({tag})", after,
                 _get(r, "eij_below_paper_bound_from_s"), "s",
                 missing or "paper: the bound holds after 3 s (at the latest)"),
            _row(f"max e after {after:g} s, free ({tag}) (Fig. 11, reading e of Eq. 32)", fb,
                 _get(r, "max_hand_error_after_3s_m"), "m",
                 missing or f"{gains}the caption's 'error of the hand', max over the starts"),
            _row(f"time from which e < {fb:g} m, free ({tag})", after,
                 _get(r, "hand_error_below_paper_bound_from_s"), "s",
                 missing or "paper: the bound holds after 3 s (at the latest)"),
        ]
    r = by_run.get("braced")
    missing = "" if r is not None else "run set 'braced' not run"
    rows += [
        _row(f"max e_12 after {after:g} s, braced (Fig. 12-13)", bb,
             _get(r, "max_e12_after_3s_m"), "m", missing),
        _row(f"max e_ij after {after:g} s, braced, all pairs", bb,
             _get(r, "max_eij_after_3s_m"), "m",
             missing or "paper: the other pairs 'are the same' as e_12"),
        _row(f"time from which all e_ij < {bb:g} m, braced", after,
             _get(r, "eij_below_paper_bound_from_s"), "s",
             missing or "paper: the bound holds after 3 s (at the latest)"),
    ]
    return rows


def _e_range(grid: Sequence[Mapping[str, Any]] | None, center: str, payload: float
             ) -> tuple[float | None, str]:
    if not grid:
        return None, "sweep not run"
    yc, zc = CENTERS[center]
    pts = [r for r in grid if _same(r.get("yc_m"), yc) and _same(r.get("zc_m"), zc)
           and _same(r.get("payload_kg"), payload)]
    if not pts:
        return None, f"no sweep points for case {center} at M = {payload:g} kg"
    vals = [v for r in pts if r.get("status") == "ok"
            for v in [_value(r.get("E_star_J"))[0]] if v is not None]
    if len(vals) < 2:
        return None, f"{len(vals)} of {len(pts)} points ran"
    note = "max - min of E* over y_d2"
    if len(vals) < len(pts):
        note += f", over the {len(vals)} of {len(pts)} points that ran"
    return max(vals) - min(vals), note


def _optimum_rows(table: Sequence[Mapping[str, Any]] | None,
                  grid: Sequence[Mapping[str, Any]] | None) -> list[dict[str, Any]]:
    P: dict[str, Any] = dict(OPTIMUM_PAPER)
    entries: dict[tuple[str, float], Mapping[str, Any]] = {}
    for r in table or []:
        name = _center_name(r.get("center"))
        m = _value(r.get("payload_kg"))[0]
        if name is not None and m is not None:
            entries[(name, round(m, 6))] = r
    missing_all = "" if table else "sweep not run"

    def entry(name: str, m: float) -> tuple[Mapping[str, Any] | None, str]:
        e = entries.get((name, round(m, 6)))
        if e is None:
            return None, missing_all or f"case {name} at M = {m:g} kg not in the sweep"
        if e.get("E_min_J") is None:
            return e, "no point of this case and payload ran"
        return e, ""

    rows = []
    for name, yd2 in P["yd2_opt_0kg_m"].items():
        e, why = entry(name, 0.0)
        rows.append(_row(f"optimal y_d2, case {name}, M = 0 kg (Fig. 16)", yd2,
                         _get(e, "yd2_opt_m"), "m", why))
    for name in CENTERS:
        for k, m in enumerate(P["payload_kg"]):
            e, why = entry(name, m)
            if name == "A":
                paper, note = P["S_opt_m"][k], why
            elif k == 0:
                paper = round(CENTERS[name][0] - P["yd2_opt_0kg_m"][name], 12)
                note = why or "paper: from its optimal y_d2 at 0 kg"
            else:
                paper, note = None, why or "the paper quotes S for case A only"
            rows.append(_row(f"optimal S = y_c - y_d2, case {name}, M = {m:.1f} kg "
                             f"(Fig. {16 + k})", paper, _get(e, "S_opt_m"), "m", note))
    for name in CENTERS:
        for k, m in enumerate(P["payload_kg"]):
            e, why = entry(name, m)
            note = why or ("paper: 0.8 kJ 'regardless of A, B and C'" if k == 0 else
                           "the paper quotes one minimum per payload")
            rows.append(_row(f"minimum E*(T), case {name}, M = {m:.1f} kg (Fig. {16 + k})",
                             P["E_min_J"][k], _get(e, "E_min_J"), "J", note))
    for m, paper in P["E_range_A_J"].items():
        val, note = _e_range(grid, "A", float(m))
        rows.append(_row(f"max - min E*(T), case A, M = {float(m):.1f} kg "
                         f"(Fig. {16 + round(float(m) / 0.2)})", paper, val, "J", note))
    return rows


def comparison_rows(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The table "paper vs this run": one row per number that the paper's Sec. 4 quotes.

    Rows: the energy ratio and the i_1, v_1 ratios (Sec. 4.2); the free bound 0.019 m after
    3 s on both readings (e_ij of Eq. 33 and e of Eq. 32) for each gain set, each with the time
    from which it holds; the braced bound 5.8e-5 m on e_12 and on all pairs (Sec. 4.5); the
    optimal y_d2 at 0 kg for A, B, C, the optimal S and the minimum E* for each payload and
    centre, and the max - min range of E* for case A at 0 and 1.2 kg (Sec. 4.6).

    Args:
        results: the dict of ``results.json`` (see the module docstring); missing pieces give
            rows with ``ours`` None and a note.

    Returns:
        Dicts with :data:`COLUMNS`: ``quantity``, ``paper``, ``ours``, ``difference`` (ours -
        paper, absolute), ``relative_difference`` (ours / paper - 1; None when the paper's value
        is 0 or a value is missing), ``unit``, ``note``.
    """
    return [*_energy_rows(results.get("energy")),
            *_convergence_rows(results.get("convergence")),
            *_optimum_rows(results.get("sweep"), results.get("sweep_grid"))]


# ------------------------------------------------------------------------------------ markdown
def _fmt(x: Any) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.3g}"
        return f"{x:.4g}"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    if isinstance(x, Mapping):
        return json.dumps(x, default=str)
    return str(x)


def _cell(x: Any) -> str:
    return _fmt(x).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return out


def comparison_markdown(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """The comparison table as markdown lines (relative differences in %)."""
    def rel(x: Any) -> str:
        return "n/a" if x is None else f"{100.0 * x:+.1f} %"

    return _table(
        ("Quantity", "Paper", "Ours", "Difference", "Relative", "Unit", "Note"),
        ((r["quantity"], r["paper"], r["ours"], r["difference"], rel(r["relative_difference"]),
          r["unit"], r["note"]) for r in rows))


#: report section -> (title, figure keys of :func:`bracing.plots.all_figures`)
SECTIONS = {
    "energy": ("Energy consumption (Sec. 4.2, Fig. 3-6)", ("fig03", "fig04", "fig05", "fig06")),
    "tracking": ("Tracking and convergence (Sec. 4.3-4.5, Fig. 7-13)",
                 ("fig07", "fig08", "fig09", "fig10", "fig11_13")),
    "optimum": ("Bracing-position optimisation (Sec. 4.6, Fig. 14-22)",
                ("fig14_15", "fig16", "fig17", "fig18", "fig19", "fig20", "fig21", "fig22",
                 "optimum")),
}
CAPTIONS = {
    "beyond_fair": "Beyond the paper: braced, free (Eq. 31) and free with gravity compensation",
    "beyond_online": "Beyond the paper: online bracing after a 1 kg pick-up, against two fixed "
                     "braces and the seek",
    "beyond_seek": "Beyond the paper: the seek on case A, target and power against the optimum "
                   "of bracing optimize",
    "fig03": "Fig. 3: hand position y(t), z(t), braced vs free, with the target",
    "fig04": "Fig. 4: energy E(t) of Eq. 30, braced vs free",
    "fig05": "Fig. 5: motor currents (a) and voltages (b), free",
    "fig06": "Fig. 6: motor currents (a) and voltages (b), braced",
    "fig07": "Fig. 7: target circle and the nine initial hand positions",
    "fig08": "Fig. 8: hand y(t), z(t) of the nine starts, braced",
    "fig09": "Fig. 9: hand y(t), z(t) of the nine starts, free, gain sets (a)-(c)",
    "fig10": "Fig. 10: arm configurations from start 1, braced (a) and free (b)",
    "fig11_13": "Fig. 11-13: e_ij(t) and e(t) free; e_12(t) braced, linear and log",
    "fig14_15": "Fig. 14-15: circles A, B, C with initial arms; brace positions w1..w17",
    "optimum": "Optimal S and minimum E*(T) over the payload, ours vs the paper",
}


def _figures(figures: Mapping[str, str], keys: Iterable[str], out_dir: Path) -> list[str]:
    lines = []
    for key in keys:
        if key not in figures:
            continue
        rel = os.path.relpath(Path(figures[key]).resolve(), out_dir.resolve())
        caption = CAPTIONS.get(key)
        if caption is None and key.startswith("fig") and key[3:].isdigit():
            caption = f"Fig. {key[3:]}: E*(T) over the brace position y_d2, A, B, C"
        caption = caption or key
        lines += [f"![{caption}]({Path(rel).as_posix()})", "", f"*{caption}*", ""]
    return lines


def _energy_section(energy: Mapping[str, Any] | None) -> list[str]:
    if not energy:
        return ["The energy experiment was not run.", ""]
    lines = [f"- E(T) braced: {_fmt(energy.get('braced_J'))} J, free: "
             f"{_fmt(energy.get('free_J'))} J, ratio {_fmt(energy.get('ratio'))} "
             "(paper: about 0.1)"]
    for key, label in (("rms_hand_error_braced_m", "RMS hand error braced"),
                       ("rms_hand_error_free_m", "RMS hand error free"),
                       ("mean_fn_N", "mean brace force f_n (braced)")):
        if key in energy:
            unit = "N" if key.endswith("_N") else "m"
            lines.append(f"- {label}: {_fmt(energy[key])} {unit}")
    lines.append("")
    cols = [("mean_abs_current_ratio", "mean abs i ratio"),
            ("mean_abs_voltage_ratio", "mean abs v ratio"),
            ("per_joint_braced_J", "E_j braced [J]"), ("per_joint_free_J", "E_j free [J]")]
    cols = [(k, h) for k, h in cols if isinstance(energy.get(k), (list, tuple))]
    if cols:
        n = max(len(energy[k]) for k, _ in cols)
        lines += _table(["joint", *[h for _, h in cols]],
                        ([j + 1, *[_get(energy, k, j) for k, _ in cols]] for j in range(n)))
        lines.append("")
    return lines


def _convergence_section(conv: Sequence[Mapping[str, Any]] | None) -> list[str]:
    if not conv:
        return ["The tracking experiment was not run.", ""]
    keys = ("run", "kp", "kd", "max_eij_after_3s_m", "max_e12_after_3s_m",
            "max_hand_error_after_3s_m", "rms_hand_error_m", "paper_bound_m",
            "eij_below_paper_bound_from_s", "hand_error_below_paper_bound_from_s", "stopped")
    head = ("run", "K_p [N/m]", "K_d [N·s/m]", "max e_ij after 3 s [m]", "max e_12 after 3 s [m]",
            "max e after 3 s [m]", "RMS e [m]", "paper bound [m]", "e_ij below bound from [s]",
            "e below bound from [s]", "stopped runs")
    return [*_table(head, ([r.get(k) for k in keys] for r in conv)), ""]


def _optimum_section(table: Sequence[Mapping[str, Any]] | None) -> list[str]:
    if not table:
        return ["The sweep was not run.", ""]
    rows = []
    for r in table:
        name = _center_name(r.get("center")) or _fmt(r.get("center"))
        rows.append([name, r.get("center"), r.get("payload_kg"), r.get("yd2_opt_m"),
                     r.get("S_opt_m"), r.get("E_min_J")])
    return [*_table(("case", "centre [m]", "M [kg]", "optimal y_d2 [m]", "optimal S [m]",
                     "minimum E* [J]"), rows), ""]


def _not_run_section(grid: Sequence[Mapping[str, Any]] | None) -> list[str]:
    if not grid:
        return ["No sweep grid in the results.", ""]
    bad = [r for r in grid if r.get("status") != "ok"]
    lines = [f"{len(bad)} of {len(grid)} sweep points did not run.", ""]
    if not bad:
        return lines
    counts = Counter(str(r.get("status")) for r in bad)
    lines += [*_table(("status", "points"), sorted(counts.items())), ""]
    lines += _table(("key", "case", "y_d2 [m]", "M [kg]", "status", "reason"),
                    ([r.get("key"), _center_name((r.get("yc_m"), r.get("zc_m"))) or "other",
                      r.get("yd2_m"), r.get("payload_kg"), r.get("status"), r.get("reason")]
                     for r in bad))
    lines.append("")
    return lines


def _beyond_section(beyond: Mapping[str, Any] | None) -> list[str]:
    """The fair free baseline (braced, free of Eq. 31, free with gravity compensation) and
    online bracing, from this run."""
    if not beyond:
        return ["The experiments beyond the paper were not run.", ""]
    lines = ["### What the brace saves against a free arm that holds its weight", "",
             "The paper's free controller (Eq. 31) has no gravity model: the free arm sags and "
             "its shoulder joints pay most of its energy. `free + g(q)` adds the arm's gravity "
             "torque (scenarios `fig4_free_gc`, `ur5_table_free_gc`).", ""]
    rows = []
    for arm, row in (beyond.get("fair_baseline") or {}).items():
        for name, label in (("braced", "braced (Eq. 25)"), ("free", "free (Eq. 31)"),
                            ("free_gc", "free + g(q)")):
            r = row.get(name) or {}
            rows.append([arm, label, r.get("duration_s"), r.get("energy_J"),
                         r.get("rms_hand_error_m"), r.get("max_hand_error_after_3s_m"),
                         r.get("stop_reason") or ""])
        rows.append([arm, "**braced / free**", "", row.get("braced_over_free"), "", "", ""])
        rows.append([arm, "**braced / free + g(q)**", "", row.get("braced_over_free_gc"), "",
                     "", ""])
    lines += [*_table(("arm", "run", "T [s]", "E(T) [J]", "RMS e [m]", "max e after 3 s [m]",
                       "stopped"), rows), ""]
    online = beyond.get("online") or {}
    if online:
        e = online.get("energy_J") or {}
        lines += ["### Online bracing: a payload the controller is not told", "",
                  "`pickup_online`: at t = 10 s the hand lifts 1.0 kg (over 0.5 s). The "
                  "controller estimates it (momentum observer) and slides the elbow along the "
                  "floor to the map's optimal brace for the estimate; compared with the brace "
                  "fixed at the 0 kg optimum (0.40 m) and at the 1.0 kg optimum (0.65 m).", ""]
        lines += [*_table(("run", "E(T) [J]"), sorted(e.items())), ""]
        lines += [f"- saving against the better fixed brace over T = "
                  f"{_fmt(online.get('duration_s'))} s: "
                  f"{_fmt(100 * online['saving_vs_best_fixed'])} % (where it comes from and what "
                  "it costs: docs/differences.md, \"Online bracing\")",
                  f"- largest relative error of the estimate from 2 s after the pick-up: "
                  f"{_fmt(online.get('estimate_relative_error_from_2s_after_pickup'))}",
                  f"- max |f_n - f_nd| after 1 s: {_fmt(online.get('max_fn_error_after_1s_N'))} "
                  f"N; lift-offs: {_fmt(online.get('lift_offs'))}; the elbow travels "
                  f"{_fmt(online.get('brace_travel_m'))} m with its residual at most "
                  f"{_fmt(online.get('max_constraint_violation_m'))} m", ""]
    lines += _seek_section(beyond.get("seek") or {})
    return lines


def _seek_section(seek: Mapping[str, Any]) -> list[str]:
    """The seek without a map (case A from both sides at two payloads; pickup_online)."""
    if not seek:
        return []
    lines = ["### The seek: the brace finds its place without a map", "",
             "`seek_case_a`: case A (Fig. 14), the payload estimated from 0 kg, the elbow "
             "starting at 0.40 m or 0.85 m. Every 0.5 s the controller may re-plan: it predicts "
             "with its own model, from its present state, the energy of one circle period 10 s "
             "ahead for 5 candidate targets along the floor and steps to the vertex of the "
             "parabola through the best (docs/assumptions.md). Against the optimum `bracing "
             "optimize` finds on the same cell (E*, Eq. 35) and a run braced there from the "
             "start, over the last 30 s:", ""]
    rows = [[name, c.get("final_target_m"), c.get("optimum_m"),
             c.get("max_distance_to_optimum_last_30s_m"), c.get("settled_within_1cm_s"),
             c.get("energy_last_30s_J"), c.get("fixed_energy_last_30s_J"),
             c.get("max_fn_error_after_1s_N")] for name, c in (seek.get("cases") or {}).items()]
    lines += [*_table(("run", "target at T [m]", "optimum [m]", "max distance, last 30 s [m]",
                       "within 1 cm from [s]", "E last 30 s [J]", "braced at the optimum [J]",
                       "max abs(f_n - f_nd) [N]"), rows), ""]
    if seek.get("pickup_over_map") is not None:
        lines += [f"- `pickup_online` with the seek instead of the map: "
                  f"{_fmt(100 * seek['pickup_saving_vs_best_fixed'])} % below the better fixed "
                  f"brace; the map's energy is {_fmt(1 / seek['pickup_over_map'])} of the seek's "
                  "(the map answers at once, the seek searches: docs/differences.md, \"The "
                  "seek\")", ""]
    return lines


def write_report(results: Mapping[str, Any], figures: Mapping[str, str],
                 out_dir: str | os.PathLike[str], replay_html: str | None = None) -> Path:
    """Write ``out_dir/report.md``: title, settings, the comparison table (every row with its
    difference), a section per experiment with its figures (relative links), the sweep points
    that did not run (counts by reason and the list), the link to the side-by-side replay, the
    assumptions, and any figure not placed in a section.

    Args:
        results: the ``results.json`` dict (see the module docstring).
        figures: figure key -> PNG path (keys of :func:`bracing.plots.all_figures`).
        out_dir: the output folder; created if needed.
        replay_html: path of the meshcat replay HTML (relative: to ``out_dir``), or None.

    Returns:
        The path of ``report.md``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = results.get("settings") or {}
    mode = settings.get("mode") or ("quick" if settings.get("quick") else
                                    "full" if settings.get("quick") is False else None)
    lines = ["# Elbow bracing: reproduction of the paper's Sec. 4", ""]
    lines += ["Paper: *Merits concerning energy-consumption and trajectory-tracking accuracy "
              "derived from elbow-bracing robot*. Every number it quotes is compared below with "
              "this run" + (f" ({mode} settings)." if mode else "."), ""]
    lines += ["## Settings", ""]
    lines += [f"- {k}: {_fmt(v)}" for k, v in settings.items()] or ["- (none recorded)"]
    lines.append("")
    rows = comparison_rows(results)
    lines += ["## Paper vs this run", "",
              "Difference = ours - paper; relative = ours / paper - 1. Every row that differs by "
              "more than 20 % is explained in docs/differences.md of the repository.", ""]
    lines += [*comparison_markdown(rows), ""]
    placed: set[str] = set()
    sections = {
        "energy": _energy_section(results.get("energy")),
        "tracking": _convergence_section(results.get("convergence")),
        "optimum": _optimum_section(results.get("sweep")),
    }
    for key, (title, fig_keys) in SECTIONS.items():
        lines += [f"## {title}", "", *sections[key]]
        if key == "optimum":  # Fig. 16-22 at other payloads too
            fig_keys = (*fig_keys, *sorted(k for k in figures if k.startswith("fig16_22")))
        lines += _figures(figures, fig_keys, out)
        placed.update(fig_keys)
        if key == "optimum":
            lines += ["### Sweep points that did not run", "",
                      *_not_run_section(results.get("sweep_grid"))]
    if "beyond" in results:
        lines += ["## Beyond the paper", "", *_beyond_section(results.get("beyond"))]
        keys = ("beyond_fair", "beyond_online", "beyond_seek")
        lines += _figures(figures, keys, out)
        placed.update(keys)
    lines += ["## Replay", ""]
    if replay_html:
        target = Path(replay_html)   # a relative path is the report folder's
        rel = os.path.relpath((target if target.is_absolute() else out / target).resolve(),
                              out.resolve())
        lines += [f"Side-by-side meshcat replay (braced and free): [{Path(rel).name}]"
                  f"({Path(rel).as_posix()})", ""]
    else:
        lines += ["No replay was written.", ""]
    assumptions = results.get("assumptions") or {}
    if assumptions:
        lines += ["## Assumptions", ""]
        lines += [f"- **{k}**: {_fmt(v)}" for k, v in assumptions.items()]
        lines.append("")
    rest = [k for k in figures if k not in placed]
    if rest:
        lines += ["## Other figures", "", *_figures(figures, rest, out)]
    path = out / "report.md"
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return path
