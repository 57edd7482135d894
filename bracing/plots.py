"""The paper's figures (Sec. 4, Fig. 3-22), drawn from simulation results.

Every function takes data, writes one PNG and returns its path. Figures are built as
:class:`matplotlib.figure.Figure` objects printed by the Agg canvas: no ``pyplot``, so no global
figure state and no backend switch leaks into the caller (a notebook keeps its backend).

Conventions: SI units (energies in kJ where the paper quotes kJ), the paper's figure number in
every title, braced runs in blue and free runs in red throughout (:data:`BRACED_COLOR`,
:data:`FREE_COLOR`), the hand target in dashed black, the circle centres A, B, C of Eq. 36 in
:data:`CENTER_COLORS`. The paper's y and z are world columns 1 and 2.

=================================  ==========================================================
function                           paper
=================================  ==========================================================
:func:`fig03_hand`                 Fig. 3, hand y(t), z(t) braced and free, with the target
:func:`fig04_energy`               Fig. 4, E(t) of Eq. 30 braced and free
:func:`fig05_06_motor`             Fig. 5 (free) / Fig. 6 (braced), currents and voltages
:func:`fig07_starts`               Fig. 7, target circle and the nine initial hand positions
:func:`fig08_09_tracking`          Fig. 8 (braced) / Fig. 9 (a)-(c) (free), y(t), z(t)
:func:`fig10_configurations`       Fig. 10, stroboscopic arm configurations from start 1
:func:`fig11_13_convergence`       Fig. 11-13, e_ij(t) and e(t) (Eq. 32-33)
:func:`fig14_15_setup`             Fig. 14-15, circles A, B, C and brace positions w1..w17
:func:`fig16_22_energy`            Fig. 16-22, E*(T) of Eq. 35 over y_d2, one payload each
:func:`optimum_summary`            Sec. 4.6 text: S_opt and E_min over the payload
:func:`all_figures`                every figure the given data allow, keyed for the report
=================================  ==========================================================
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib import cm, colors
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from bracing import canvas
from bracing.metrics import energy, hand_error
from bracing.paper import CENTERS, YD2_M, center_name, energy_figure
from bracing.paper import OPTIMUM as PAPER_OPTIMUM
from bracing.paper import PAYLOADS_KG as PAYLOADS_KG
from bracing.paper import TRACKING as PAPER_TRACKING
from bracing.sweep.table import finite_or_none

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from bracing.experiments.energy import EnergyExperiment
    from bracing.experiments.optimum import SetupPoses
    from bracing.experiments.tracking import TrackingExperiment
    from bracing.model import RobotModel
    from bracing.result import SimulationResult
    from bracing.scenario import Scenario

PathLike = str | os.PathLike[str]

#: colour of braced runs in every figure
BRACED_COLOR = "tab:blue"
#: colour of free runs in every figure
FREE_COLOR = "tab:red"
#: colour of the hand target
TARGET_COLOR = "black"
#: colour of the paper's values
PAPER_COLOR = "0.25"
#: colour of the circle centres A, B, C of Eq. 36
CENTER_COLORS = {"A": "tab:green", "B": "tab:purple", "C": "tab:orange"}
#: markers of the circle centres A, B, C
CENTER_MARKERS = {"A": "o", "B": "^", "C": "v"}
#: colour maps of many braced / free runs (starts, times)
BRACED_CMAP, FREE_CMAP = "Blues", "Reds"
#: shades of the free gain sets (a)-(c) of Fig. 9
FREE_SET_COLORS = {"a": "#f4a582", "b": "#e0605a", "c": "#b2182b"}
#: markers of the points of a sweep that did not run, by status
REASON_MARKERS = {"unreachable": "x", "flat": "v", "painleve": "s", "lift_off": "^",
                  "diverged": "D"}
DPI = canvas.PAPER_DPI


# ------------------------------------------------------------------------------------ helpers
def _figure(w: float, h: float) -> Figure:
    return canvas.figure(w, h)


def _save(fig: Figure, path: PathLike) -> Path:
    """Write ``fig`` as PNG, whole or not at all, over a missing or empty file or a PNG bracing
    wrote (:func:`bracing.canvas.save_atomic`; its Software chunk says bracing)."""
    return canvas.save_atomic(fig, path, "figure", dpi=DPI)


def _mode_color(result: SimulationResult) -> str:
    return BRACED_COLOR if result.scenario.mode == "braced" else FREE_COLOR


def _stop_note(result: SimulationResult) -> str:
    if not result.stop_reason:
        return ""
    return f" (stopped: {result.stop_reason} at {result.t[-1]:.2f} s)"


def _cmap(name: str) -> colors.Colormap:
    import matplotlib

    return matplotlib.colormaps[name]


def _center_name(yc: float, zc: float) -> str:
    return center_name(yc, zc)


def _center_color(name: str, k: int) -> Any:
    return CENTER_COLORS.get(name, f"C{(k + 4) % 10}")


def _fig_number(payload_kg: float) -> int | None:
    return energy_figure(payload_kg)


def _circle(center: Sequence[float], radius: float, k: int = 200) -> tuple[np.ndarray, np.ndarray]:
    s = np.linspace(0.0, 2.0 * np.pi, k)
    return center[0] + radius * np.cos(s), center[1] + radius * np.sin(s)


def _floor(ax: Axes, y0: float, y1: float) -> None:
    ax.axhline(0.0, color="0.35", lw=1.0, zorder=0)
    ax.fill_between([y0, y1], [0.0, 0.0], [-0.05, -0.05], color="0.85", zorder=0, lw=0)


@functools.lru_cache(maxsize=8)
def _robot(robot: str, hand_frame: str, locked: tuple[str, ...]) -> RobotModel:
    from bracing.model import RobotModel

    return RobotModel(robot, hand_frame, locked_joints=locked)


def arm_points(scenario: Scenario, q: np.ndarray, axes: Sequence[int] = (1, 2)) -> np.ndarray:
    """Joint origins from the first joint to the hand at configuration q [rad], projected on the
    world ``axes`` (the paper's y, z): an (n + 1, 2) polyline [m] for a stick figure."""
    import pinocchio as pin

    robot = _robot(scenario.robot, scenario.hand_frame, tuple(scenario.locked_joints))
    model, data = robot.model, robot.data
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    pin.updateFramePlacements(model, data)
    pts = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
    pts.append(data.oMf[robot.hand_fid].translation.copy())
    return np.array(pts)[:, list(axes)]


def _draw_arm(ax: Axes, pts: np.ndarray, color: Any, lw: float = 2.0, alpha: float = 1.0,
              label: str | None = None, zorder: float = 3) -> None:
    ax.plot(pts[:, 0], pts[:, 1], "-", color=color, lw=lw, alpha=alpha, label=label,
            solid_capstyle="round", zorder=zorder)
    ax.plot(pts[:-1, 0], pts[:-1, 1], "o", ms=3.0, mfc="white", mec=color, alpha=alpha,
            zorder=zorder + 0.1)
    ax.plot(pts[-1, 0], pts[-1, 1], "o", ms=3.5, color=color, alpha=alpha, zorder=zorder + 0.1)


def _target_of(result: SimulationResult) -> tuple[tuple[float, float], float]:
    sc = result.scenario
    c = sc.target.center_m
    if len(c) == 2:
        return (float(c[0]), float(c[1])), float(sc.target.radius_m)
    return (float(c[1]), float(c[2])), float(sc.target.radius_m)


def _target_curve(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """The target drawn in the y-z plane: the circle (Eq. 26-27), or the path of the reference
    r_d(t) at the samples for a target that is not a circle (waypoints, a CSV file)."""
    if result.scenario.target.kind != "circle":
        return result.hand_d[:, 1], result.hand_d[:, 2]
    center, radius = _target_of(result)
    return _circle(center, radius)


def _first_run(exp: TrackingExperiment) -> SimulationResult:
    for rs in exp.runs.values():
        if rs:
            return rs[0]
    raise ValueError("the tracking experiment holds no runs")


def _free_names(exp: TrackingExperiment) -> list[str]:
    return sorted(n for n in exp.runs if n.startswith("free"))


def _free_color(name: str) -> str:
    return FREE_SET_COLORS.get(name.split("_")[-1], FREE_COLOR)


def _gain_label(exp: TrackingExperiment, name: str) -> str:
    try:
        kp, kd = exp.gains(name)
    except (KeyError, IndexError):
        return name
    return f"K_p = {kp:g} N/m, K_d = {kd:g} N·s/m"


# ------------------------------------------------------------------------------ Fig. 3 and 4
def fig03_hand(exp: EnergyExperiment, path: PathLike) -> Path:
    """Fig. 3: hand position y(t), z(t) [m] of the braced and the free run, with the target
    (Eq. 26-27) dashed; the legend gives each run's RMS hand error e (Eq. 32)."""
    fig = _figure(7.0, 5.0)
    axs = fig.subplots(2, 1, sharex=True)
    ref = exp.braced
    for ax, col, name in zip(axs, (1, 2), ("y", "z"), strict=True):
        ax.plot(ref.t, ref.hand_d[:, col], "--", color=TARGET_COLOR, lw=1.0,
                label=f"target {name}_d4(t)")
        for res, label in ((exp.braced, "braced"), (exp.free, "free")):
            e = hand_error(res)
            rms = float(np.sqrt(np.mean(e * e))) if e.size else float("nan")
            ax.plot(res.t, res.hand[:, col], color=_mode_color(res), lw=1.3,
                    label=f"{label} (RMS e = {rms * 1e3:.3g} mm){_stop_note(res)}")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7, loc="best")
    axs[1].set_xlabel("t [s]")
    fig.suptitle("Fig. 3  Position time profile of the hand, braced vs free")
    return _save(fig, path)


def fig04_energy(exp: EnergyExperiment, path: PathLike) -> Path:
    """Fig. 4: E(t) = Σ_j ∫ v_j i_j dt of Eq. 30 [kJ], braced and free, final values and their
    ratio annotated."""
    fig = _figure(7.0, 4.2)
    ax = fig.subplots()
    finals = {}
    for res, label in ((exp.braced, "braced"), (exp.free, "free")):
        E = energy(res)
        finals[label] = float(E[-1])
        c = _mode_color(res)
        ax.plot(res.t, E / 1e3, color=c, lw=1.5, label=f"{label}{_stop_note(res)}")
        ax.annotate(f"{E[-1] / 1e3:.3g} kJ", (res.t[-1], E[-1] / 1e3), xytext=(-4, 6),
                    textcoords="offset points", ha="right", color=c, fontsize=9)
    ratio = finals["braced"] / finals["free"] if finals["free"] else float("nan")
    ax.text(0.02, 0.95, f"E_braced(T) / E_free(T) = {ratio:.3g}   (paper: about 0.1)",
            transform=ax.transAxes, va="top", fontsize=9,
            bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"})
    ax.set_xlabel("t [s]")
    ax.set_ylabel("E(t) [kJ]")
    ax.margins(y=0.1)
    ax.grid(alpha=0.3)
    ax.legend(loc="center left", fontsize=8)
    fig.suptitle("Fig. 4  Energy consumption E(t) of Eq. 30, braced vs free")
    return _save(fig, path)


def fig05_06_motor(result: SimulationResult, path: PathLike, title: str | None = None) -> Path:
    """Fig. 5 (free) or Fig. 6 (braced): motor currents i_j(t) [A] (a) and voltages v_j(t) [V]
    (b) of every joint. ``title`` defaults to the figure number from the run's mode."""
    if title is None:
        title = ("Fig. 6  Motor currents and voltages with 2nd-link bracing"
                 if result.scenario.mode == "braced"
                 else "Fig. 5  Motor currents and voltages without bracing")
    fig = _figure(7.0, 5.5)
    axs = fig.subplots(2, 1, sharex=True)
    n = result.n
    joint_colors = [_cmap("viridis")(x) for x in np.linspace(0.0, 0.85, n)]
    for j in range(n):
        axs[0].plot(result.t, result.i[:, j], color=joint_colors[j], lw=1.1, label=f"i_{j + 1}")
        axs[1].plot(result.t, result.v[:, j], color=joint_colors[j], lw=1.1, label=f"v_{j + 1}")
    axs[0].set_ylabel("current i [A]")
    axs[1].set_ylabel("voltage v [V]")
    axs[0].set_title("(a) motor currents", fontsize=9, loc="left")
    axs[1].set_title("(b) motor voltages", fontsize=9, loc="left")
    axs[1].set_xlabel("t [s]")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=n, loc="best")
    fig.suptitle(f"{title} ({result.scenario.mode}){_stop_note(result)}", color=_mode_color(
        result))
    return _save(fig, path)


# --------------------------------------------------------------------------- Fig. 7 to 13
def fig07_starts(exp_tracking: TrackingExperiment, path: PathLike) -> Path:
    """Fig. 7: the target circle, the nine initial hand positions numbered 1-9 and the initial
    arm of start 1 (braced run when there is one), elbow on the floor z = 0."""
    exp = exp_tracking
    ref = exp.runs["braced"][0] if exp.runs.get("braced") else _first_run(exp)
    center, _ = _target_of(ref)
    fig = _figure(6.5, 4.5)
    ax = fig.subplots()
    cy, cz = _target_curve(ref)
    circle = ref.scenario.target.kind == "circle"
    ax.plot(cy, cz, "--", color=TARGET_COLOR, lw=1.0,
            label="target circle (Eq. 26-27)" if circle else "target path")
    if circle:
        ax.plot(*center, "+", color=TARGET_COLOR, ms=8)
    pts = arm_points(ref.scenario, ref.q[0], ref.hand_axes[:2] if len(ref.hand_axes) >= 2
                     else (1, 2))
    _draw_arm(ax, pts, _mode_color(ref), label=f"initial arm, start 1 ({ref.scenario.mode})")
    starts = np.asarray(exp.starts, dtype=float)
    ax.plot(starts[:, 0], starts[:, 1], "o", color="0.2", ms=5, mfc="white", zorder=5,
            label="initial hand positions")
    for k, (y, z) in enumerate(starts):
        ax.annotate(str(k + 1), (y, z), xytext=(5, 4), textcoords="offset points", fontsize=9,
                    zorder=6)
    if ref.p:
        ax.plot(ref.brace[0, 0, 1], ref.brace[0, 0, 2], "s", color=BRACED_COLOR, ms=6,
                label="initial elbow (brace point)")
    y0, y1 = min(pts[:, 0].min(), cy.min()) - 0.1, max(pts[:, 0].max(), cy.max()) + 0.1
    _floor(ax, y0, y1)
    ax.set_xlim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("z [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    fig.suptitle("Fig. 7  Target trajectory and initial hand positions")
    return _save(fig, path)


def _tracking_rows(axs: Any, exp: TrackingExperiment, name: str, cmap: str) -> None:
    rs = exp.runs[name]
    shades = [_cmap(cmap)(x) for x in np.linspace(0.35, 0.95, max(len(rs), 1))]
    ref = rs[0]
    for ax, col, lab in zip(axs, (1, 2), ("y", "z"), strict=True):
        for k, res in enumerate(rs):
            ax.plot(res.t, res.hand[:, col], color=shades[k], lw=0.9,
                    label=f"start {k + 1}{_stop_note(res)}")
        ax.plot(ref.t, ref.hand_d[:, col], "--", color=TARGET_COLOR, lw=1.0, label="target")
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(alpha=0.3)


def fig08_09_tracking(exp_tracking: TrackingExperiment, name: str, path: PathLike) -> Path:
    """Fig. 8 (``name="braced"``) or Fig. 9 (``name="free"``): hand y(t) and z(t) [m] of all
    nine starts with the target dashed.

    ``"free"`` draws one figure with a row per gain set (a), (b), (c) (runs ``free_a``,
    ``free_b``, ``free_c``); a single run set (``"free_c"``, ``"braced"``) draws one row. Starts
    are shaded from light (start 1) to dark (start 9) in the braced (blue) or free (red) map.
    """
    exp = exp_tracking
    names = _free_names(exp) if name == "free" else [name]
    if not names or any(n not in exp.runs for n in names):
        raise KeyError(f"no tracking runs '{name}'; runs are {sorted(exp.runs)}")
    fig = _figure(10.0, 2.6 * len(names) + 0.8)
    axs = np.atleast_2d(fig.subplots(len(names), 2, sharex=True))
    for r, nm in enumerate(names):
        cmap = BRACED_CMAP if nm == "braced" else FREE_CMAP
        _tracking_rows(axs[r], exp, nm, cmap)
        tag = f"({nm.split('_')[1]}) " if nm.startswith("free_") else ""
        axs[r, 0].set_title(f"{tag}{nm}: {_gain_label(exp, nm)}", fontsize=9, loc="left")
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    axs[0, 1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                     borderaxespad=0.0)
    if name == "braced":
        title = "Fig. 8  Hand position time profiles with constraint (braced), nine starts"
    else:
        title = "Fig. 9  Hand position time profiles without constraint (free), nine starts"
    fig.suptitle(title)
    return _save(fig, path)


def _strobe_times(t_end: float, fine_dt: float, fine_until: float, coarse_dt: float) -> np.ndarray:
    fine = np.arange(0.0, min(fine_until, t_end) + 1e-9, fine_dt)
    coarse = np.arange(fine_until + coarse_dt, t_end + 1e-9, coarse_dt)
    return np.concatenate([fine, coarse])


def fig10_configurations(exp_tracking: TrackingExperiment, path: PathLike,
                         free_name: str = "free_c", start: int = 0, fine_dt_s: float = 0.5,
                         fine_until_s: float = 5.0, coarse_dt_s: float = 2.5) -> Path:
    """Fig. 10: stroboscopic stick figures of the arm from start 1 (``start`` is 0-based),
    braced (a) and free (b; gain set (c) by default, the braced run's gains), every
    ``fine_dt_s`` up to ``fine_until_s``, then every ``coarse_dt_s``; colour darkens with time
    (colour bar), the hand path is dotted, the floor z = 0 and the target circle are drawn, equal
    aspect."""
    exp = exp_tracking
    panels = [(n, lab) for n, lab in (("braced", "(a) with constraint (braced)"),
                                      (free_name, f"(b) without constraint ({free_name})"))
              if exp.runs.get(n)]
    if not panels:
        raise KeyError(f"no 'braced' or '{free_name}' runs; runs are {sorted(exp.runs)}")
    fig = _figure(5.2 * len(panels), 5.0)
    axs = np.atleast_1d(fig.subplots(1, len(panels)))
    t_all = max(exp.runs[n][start].t[-1] for n, _ in panels)
    norm = colors.Normalize(0.0, t_all)
    box_lo, box_hi = np.full(2, np.inf), np.full(2, -np.inf)
    for ax, (nm, lab) in zip(axs, panels, strict=True):
        res = exp.runs[nm][start]
        cmap = _cmap(BRACED_CMAP if nm == "braced" else FREE_CMAP)
        cy, cz = _target_curve(res)
        ax.plot(cy, cz, "--", color=TARGET_COLOR, lw=1.0, label="target")
        ax.plot(res.hand[:, 1], res.hand[:, 2], ":", color="0.4", lw=0.8, label="hand path")
        times = _strobe_times(float(res.t[-1]), fine_dt_s, fine_until_s, coarse_dt_s)
        idx = np.unique([int(np.argmin(np.abs(res.t - tt))) for tt in times])
        lo = np.array([np.inf, np.inf])
        hi = -lo
        for k in idx:
            pts = arm_points(res.scenario, res.q[k], res.hand_axes[:2])
            lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
            c = cmap(0.3 + 0.7 * norm(res.t[k]))
            _draw_arm(ax, pts, c, lw=1.4, alpha=0.9, zorder=3 + res.t[k] / max(t_all, 1e-9))
        box_lo = np.minimum(box_lo, [min(lo[0], cy.min()), min(lo[1], cz.min(), 0.0)])
        box_hi = np.maximum(box_hi, [max(hi[0], cy.max()), max(hi[1], cz.max())])
        ax.set_title(f"{lab}{_stop_note(res)}", fontsize=9, loc="left")
        ax.set_xlabel("y [m]")
        ax.grid(alpha=0.3)
        sm = cm.ScalarMappable(norm=norm, cmap=colors.ListedColormap(
            cmap(np.linspace(0.3, 1.0, 128))))
        fig.colorbar(sm, ax=ax, label="t [s]", shrink=0.7)
    box_lo, box_hi = box_lo - 0.1, box_hi + 0.1
    for ax in axs:  # the same window in both panels, equal aspect
        _floor(ax, box_lo[0], box_hi[0])
        ax.set_xlim(box_lo[0], box_hi[0])
        ax.set_ylim(box_lo[1], box_hi[1])
        ax.set_aspect("equal")
    axs[0].set_ylabel("z [m]")
    axs[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Fig. 10  Arm configurations from start {start + 1}: every {fine_dt_s:g} s to "
                 f"{fine_until_s:g} s, then every {coarse_dt_s:g} s")
    return _save(fig, path)


def fig11_13_convergence(exp_tracking: TrackingExperiment, path: PathLike,
                         free_name: str = "free_c", after_s: float = 3.0) -> Path:
    """Fig. 11-13 in one PNG of four panels.

    (Fig. 11, e_ij) the error between the hand trajectories of every pair of starts, e_ij(t) of
    Eq. 33, free run ``free_name``; (Fig. 11, e) the hand error e(t) of Eq. 32 of every start
    of the same run (the caption's reading "error of the hand"); both with the paper's 0.019 m
    bound dashed. (Fig. 12) e_12(t) braced; (Fig. 13) the same on a log axis with the paper's
    5.8e-5 m bound. The dotted vertical line is t = ``after_s``.
    """
    PAPER = PAPER_TRACKING
    exp = exp_tracking
    fig = _figure(10.0, 7.0)
    axs = fig.subplots(2, 2)
    free_bound, braced_bound = PAPER["free_bound_m"], PAPER["braced_bound_m"]
    # Fig. 11
    ax_ij, ax_e = axs[0]
    if exp.runs.get(free_name):
        rs = exp.runs[free_name]
        t = rs[0].t
        pe = exp.pair_errors(free_name)
        shades = [_cmap(FREE_CMAP)(x) for x in np.linspace(0.35, 0.95, max(len(pe), 1))]
        for k, e in enumerate(pe.values()):
            ax_ij.plot(t[: len(e)], e, color=shades[k], lw=0.7,
                       label="e_ij, all pairs" if k == 0 else None)
        shades9 = [_cmap(FREE_CMAP)(x) for x in np.linspace(0.35, 0.95, len(rs))]
        for k, res in enumerate(rs):
            ax_e.plot(res.t, hand_error(res), color=shades9[k], lw=0.8, label=f"start {k + 1}")
    else:
        for ax in (ax_ij, ax_e):
            ax.text(0.5, 0.5, f"no '{free_name}' runs", transform=ax.transAxes, ha="center")
    for ax, sym in ((ax_ij, "e_ij(t)"), (ax_e, "e(t)")):
        ax.axhline(free_bound, ls="--", color=PAPER_COLOR, lw=1.0,
                   label=f"paper bound {free_bound:g} m")
        ax.axvline(after_s, ls=":", color="0.5", lw=1.0)
        ax.set_ylabel(f"{sym} [m]")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2, loc="upper right")
    ax_ij.set_title(f"Fig. 11  e_ij (Eq. 33), free ({free_name})", fontsize=9, loc="left")
    ax_e.set_title(f"Fig. 11  hand error e (Eq. 32), free ({free_name})", fontsize=9, loc="left")
    # Fig. 12-13
    ax12, ax13 = axs[1]
    rs_b = exp.runs.get("braced") or []
    if len(rs_b) >= 2:
        e12 = exp.pair_errors("braced")[(0, 1)]
        t12 = rs_b[0].t[: len(e12)]
        for ax in (ax12, ax13):
            ax.plot(t12, e12, color=BRACED_COLOR, lw=1.2, label="e_12(t), braced")
        tail = e12[t12 >= after_s - 1e-12]
        if tail.size:
            ax13.axhline(float(tail.max()), ls="-.", color=BRACED_COLOR, lw=0.8,
                         label=f"ours, max after {after_s:g} s: {tail.max():.2g} m")
        pos = e12[e12 > 0]
        if pos.size:
            ax13.set_ylim(max(pos.min(), 1e-14) / 2, max(pos.max(), braced_bound) * 3)
    else:
        for ax in (ax12, ax13):
            ax.text(0.5, 0.5, "fewer than two braced runs", transform=ax.transAxes,
                    ha="center")
    ax13.set_yscale("log")
    ax13.axhline(braced_bound, ls="--", color=PAPER_COLOR, lw=1.0,
                 label=f"paper bound {braced_bound:g} m")
    for ax in (ax12, ax13):
        ax.axvline(after_s, ls=":", color="0.5", lw=1.0)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("e_12(t) [m]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper right")
    ax12.set_title("Fig. 12  e_12 between starts 1 and 2, braced", fontsize=9, loc="left")
    ax13.set_title("Fig. 13  e_12 braced, log axis", fontsize=9, loc="left")
    fig.suptitle("Fig. 11-13  Convergence of the trajectories from different starts")
    return _save(fig, path)


# ------------------------------------------------------------------------- Fig. 14 and 15
def fig14_15_setup(path: PathLike, yd2_m: float = 0.4, fig15_center: str = "A",
                   scenario: str = "fig16_base", poses: SetupPoses | None = None) -> Path:
    """Fig. 14 (left): the circles of the centres A, B, C (Eq. 36) with each initial arm, elbow
    at y_d2 = y_2(0) = ``yd2_m`` and hand at the centre. Fig. 15 (right): the 17 brace positions
    w1..w17 (y_d2 = 0.20 ... 1.00 m) with the initial arm of each for centre ``fig15_center``;
    positions the sweep does not run (no initial pose, links 1-2 flat on the floor, the circle
    out of reach of links 3-4: the checks of :func:`bracing.evaluate.evaluate`) are marked on
    the floor with the reason in the legend and their arm dotted.

    The arms are computed by the experiments (:func:`bracing.experiments.optimum.setup_poses`,
    the scenario's inverse kinematics): give them as ``poses``, or they are computed there from
    ``yd2_m``, ``fig15_center`` and ``scenario``. This function only draws them."""
    if poses is None:
        from bracing.experiments.optimum import setup_poses

        poses = setup_poses(yd2_m, fig15_center, scenario)
    yd2_m, fig15_center = poses.yd2_m, poses.fig15_center
    fig = _figure(12.0, 4.8)
    ax14, ax15 = fig.subplots(1, 2)
    lo, hi = np.array([0.0, 0.0]), np.array([0.0, 0.0])
    for k, (name, pose) in enumerate(poses.fig14.items()):
        c, why = pose.center_m, pose.status
        col = _center_color(name, k)
        cy, cz = _circle(c, 0.2)
        ax14.plot(cy, cz, "--", color=col, lw=1.0)
        ax14.plot(*c, "+", color=col, ms=8)
        if pose.scenario is None or pose.q0 is None:
            ax14.plot(*c, "x", color=col, ms=9, label=f"{name} {c}: no initial pose")
            continue
        pts = arm_points(pose.scenario, pose.q0, (1, 2))
        lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
        _draw_arm(ax14, pts, col, lw=3.2 - 1.0 * k,  # overlapping links 1-2 stay visible
                  label=f"case {name}: centre ({c[0]:g}, {c[1]:g}) m"
                        + (f" ({why})" if why else ""))
    ax14.plot([yd2_m], [0.0], "s", color="0.3", ms=5, label=f"elbow y_2(0) = {yd2_m:g} m")
    ax14.set_title("Fig. 14  Target circles and initial configurations of A, B, C",
                   fontsize=9, loc="left")
    # Fig. 15
    c15 = CENTERS.get(fig15_center, CENTERS["A"])
    cy, cz = _circle(c15, 0.2)
    ax15.plot(cy, cz, "--", color=TARGET_COLOR, lw=1.0,
              label=f"target, case {fig15_center} ({c15[0]:g}, {c15[1]:g}) m")
    shades = [_cmap("viridis")(x) for x in np.linspace(0.0, 0.9, len(poses.fig15))]
    failed: dict[str, list[int]] = {}
    for k, pose in enumerate(poses.fig15):
        y, why = pose.yd2_m, pose.status
        label_y = -0.07 if k % 2 == 0 else -0.12
        ax15.annotate(f"w{k + 1}", (y, label_y), ha="center", fontsize=6, color=shades[k],
                      annotation_clip=False)
        if why:
            failed.setdefault(why, []).append(k + 1)
            ax15.plot([y], [0.0], REASON_MARKERS.get(why, "x"), color="black", ms=7, zorder=7,
                      mfc="none")
        if pose.scenario is None or pose.q0 is None:
            continue
        pts = arm_points(pose.scenario, pose.q0, (1, 2))
        lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
        if why:  # drawn, but the sweep does not run it
            ax15.plot(pts[:, 0], pts[:, 1], ":", color=shades[k], lw=0.9, alpha=0.8)
        else:
            _draw_arm(ax15, pts, shades[k], lw=1.1, alpha=0.85)
            ax15.plot([y], [0.0], "s", color=shades[k], ms=4, zorder=6)
    for why, ws in failed.items():
        ax15.plot([], [], REASON_MARKERS.get(why, "x"), color="black", mfc="none",
                  label=f"not run ({why}, dotted): " + ", ".join(f"w{w}" for w in ws))
    y0, y1 = min(lo[0], 0.0) - 0.1, max(hi[0], 1.2) + 0.1
    top = max(hi[1], 0.7) + 0.15
    for ax in (ax14, ax15):
        _floor(ax, y0, y1)
        ax.set_xlim(y0, y1)
        ax.set_ylim(-0.15, top)
    ax15.set_title(f"Fig. 15  Brace positions w1..w17: y_d2 = y_2(0) = 0.20 ... 1.00 m "
                   f"(case {fig15_center})", fontsize=9, loc="left")
    for ax in (ax14, ax15):
        ax.set_aspect("equal")
        ax.set_xlabel("y [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="upper left")
    ax14.set_ylabel("z [m]")
    fig.suptitle("Fig. 14-15  Set-up of the bracing-position optimisation (Sec. 4.6)")
    return _save(fig, path)


# ------------------------------------------------------------------------ Fig. 16 to 22
def _group_centers(rows: Iterable[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(_center_name(float(r["yc_m"]), float(r["zc_m"])), []).append(r)
    return dict(sorted(groups.items()))


def fig16_22_energy(rows: Iterable[Mapping[str, Any]], payload_kg: float, path: PathLike) -> Path:
    """Fig. 16 (M = 0) ... Fig. 22 (M = 1.2 kg): E*(T) of Eq. 35 [kJ] over the brace position
    y_d2 [m] for the centres A, B, C at payload ``payload_kg``; the minimum of each curve is a
    star (its value in the legend), the top axis names w1..w17, the paper's minimum (case A,
    Sec. 4.6) is a black diamond. Points that did not run (status != "ok") sit as markers on
    the bottom axis, one marker shape per reason (legend), coloured by centre."""
    PAPER: dict[str, Any] = dict(PAPER_OPTIMUM)
    rows = [r for r in rows if abs(float(r["payload_kg"]) - payload_kg) < 1e-6]
    num = _fig_number(payload_kg)
    fig = _figure(10.5, 4.8)
    ax = fig.subplots()
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    reasons: dict[str, str] = {}
    groups = _group_centers(rows)
    all_E: list[float] = []
    for k, (name, rs) in enumerate(groups.items()):
        col = _center_color(name, k)
        ok = sorted(((float(r["yd2_m"]), finite_or_none(r.get("E_star_J"))) for r in rs
                     if r.get("status") == "ok" and finite_or_none(r.get("E_star_J")) is not None),
                    key=lambda p: p[0])
        if ok:
            y, E = np.array(ok).T
            all_E.extend(E.tolist())
            ax.plot(y, E / 1e3, "-", marker=CENTER_MARKERS.get(name, "o"), color=col, ms=3.5,
                    lw=1.3, label=f"case {name}")
            m = int(np.argmin(E))
            ax.plot(y[m], E[m] / 1e3, "*", color=col, ms=13, mec="black", mew=0.6, zorder=5,
                    label=f"min {name}: {E[m] / 1e3:.3g} kJ at y_d2 = {y[m]:.2f} m "
                          f"(S = {float(rs[0]['yc_m']) - y[m]:.2f} m)")
        else:
            ax.plot([], [], "o-", color=col, label=f"case {name} (no point ran)")
        for r in rs:
            status = str(r.get("status") or "missing")
            if status == "ok" and finite_or_none(r.get("E_star_J")) is not None:
                continue
            marker = REASON_MARKERS.get(status, "o")
            reasons.setdefault(status, marker)
            ax.plot(float(r["yd2_m"]), 0.025 + 0.035 * k, marker, color=col, ms=6,
                    mfc="none" if marker in "osD^v" else col, transform=trans, clip_on=False,
                    zorder=6)
    if num is not None:
        kidx = num - 16
        E_p = PAPER["E_min_J"][kidx]
        y_p = 0.8 - PAPER["S_opt_m"][kidx]
        ax.plot(y_p, E_p / 1e3, "D", color=PAPER_COLOR, ms=7, mfc="none", mew=1.5, zorder=6,
                label=f"paper minimum, A: y_d2 = {y_p:.2f} m, {E_p / 1e3:g} kJ")
    for status, marker in reasons.items():
        ax.plot([], [], marker, color="0.3", mfc="none" if marker in "osD^v" else "0.3",
                label=f"did not run: {status}")
    if not rows:
        ax.text(0.5, 0.5, f"no sweep points at M = {payload_kg:g} kg", transform=ax.transAxes,
                ha="center")
    if all_E:  # an empty band at the bottom for the markers of the points that did not run
        vals = np.asarray(all_E) / 1e3
        if num is not None:
            vals = np.append(vals, PAPER["E_min_J"][num - 16] / 1e3)
        lo_E, hi_E = float(vals.min()), float(vals.max())
        span = max(hi_E - lo_E, 1e-3 * max(abs(hi_E), 1.0))
        ax.set_ylim(lo_E - 0.22 * span, hi_E + 0.1 * span)
    ax.set_xlabel("brace position y_d2 [m]")
    ax.set_ylabel("E*(T) [kJ]  (Eq. 35, 3 s to T)")
    ax.grid(alpha=0.3)
    ax.set_xlim(0.15, 1.05)
    top = ax.secondary_xaxis("top")
    top.set_xticks(list(YD2_M), [f"w{k + 1}" for k in range(len(YD2_M))],
                   fontsize=6)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    head = f"Fig. {num}" if num is not None else "Fig. 16-22 (other payload)"
    fig.suptitle(f"{head}  Energy consumption E*(T) over the brace position (M = "
                 f"{payload_kg:g} kg)")
    return _save(fig, path)


def optimum_summary(table_rows: Iterable[Mapping[str, Any]], path: PathLike) -> Path:
    """Sec. 4.6 in two panels: the optimal S = y_c - y_d2 [m] (left) and the minimum E*(T)
    [kJ] (right) over the payload M [kg], ours per centre A, B, C against the paper's values
    (case A; at M = 0 the paper's optimal y_d2 for B and C too). Our curves are dodged by
    ±0.012 kg so that equal values stay visible."""
    PAPER: dict[str, Any] = dict(PAPER_OPTIMUM)
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in table_rows:
        yc, zc = (float(v) for v in r["center"])
        groups.setdefault(_center_name(yc, zc), []).append(r)
    fig = _figure(10.0, 4.2)
    ax_s, ax_e = fig.subplots(1, 2, sharex=True)
    for k, (name, rs) in enumerate(sorted(groups.items())):
        col = _center_color(name, k)
        dodge = 0.012 * (k - 1)  # [kg] so that equal values of A, B, C stay visible
        rs = sorted(rs, key=lambda r: float(r["payload_kg"]))
        for ax, fld, scale in ((ax_s, "S_opt_m", 1.0), (ax_e, "E_min_J", 1e-3)):
            pts = [(float(r["payload_kg"]), finite_or_none(r.get(fld))) for r in rs]
            pts = [(m, v * scale) for m, v in pts if v is not None]
            if pts:
                m, v = np.array(pts).T
                ax.plot(m + dodge, v, "-", marker=CENTER_MARKERS.get(name, "o"), color=col,
                        ms=5, lw=1.2, alpha=0.9, label=f"ours, case {name}")
    M = np.asarray(PAPER["payload_kg"])
    ax_s.plot(M, PAPER["S_opt_m"], "D--", color=PAPER_COLOR, mfc="none", ms=7,
              label="paper, case A")
    for name, yd2 in PAPER["yd2_opt_0kg_m"].items():
        if name == "A":
            continue
        ax_s.plot(0.0, CENTERS[name][0] - yd2, "D", color=_center_color(name, 0), mfc="none",
                  ms=10 + 3 * (name == "C"), label=f"paper, case {name} (M = 0)")
    ax_e.plot(M, np.asarray(PAPER["E_min_J"]) / 1e3, "D--", color=PAPER_COLOR, mfc="none",
              ms=7, label="paper (one value per payload)")
    ax_s.set_ylabel("optimal S = y_c - y_d2 [m]")
    ax_e.set_ylabel("minimum E*(T) [kJ]")
    ax_s.set_title("optimal bracing distance S", fontsize=9, loc="left")
    ax_e.set_title("minimum energy E*(T), Eq. 35", fontsize=9, loc="left")
    for ax in (ax_s, ax_e):
        ax.set_xlabel("payload M [kg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 16-22 summary (Sec. 4.6)  Optimal brace position and minimum energy "
                 "vs payload")
    return _save(fig, path)


# ------------------------------------------------------------------------------- all figures
def all_figures(out_dir: PathLike, energy_exp: EnergyExperiment | None = None,
                tracking_exp: TrackingExperiment | None = None,
                sweep_rows: Sequence[Mapping[str, Any]] | None = None,
                table_rows: Sequence[Mapping[str, Any]] | None = None,
                setup: bool | SetupPoses = True) -> dict[str, str]:
    """Every figure the given data allow, written to ``out_dir``; returns {key: path} with keys
    ``fig03``, ``fig04``, ``fig05``, ``fig06``, ``fig07``, ``fig08``, ``fig09``, ``fig10``,
    ``fig11_13``, ``fig14_15`` (when ``setup``: the arms of
    :func:`bracing.experiments.optimum.setup_poses`, or True to compute them there),
    ``fig16`` ... ``fig22`` (one per payload present in ``sweep_rows``), ``optimum`` — the keys
    :func:`bracing.report.write_report` places in its sections."""
    out = Path(out_dir)
    figs: dict[str, str] = {}
    if energy_exp is not None:
        figs["fig03"] = str(fig03_hand(energy_exp, out / "fig03_hand.png"))
        figs["fig04"] = str(fig04_energy(energy_exp, out / "fig04_energy.png"))
        figs["fig05"] = str(fig05_06_motor(energy_exp.free, out / "fig05_motor_free.png"))
        figs["fig06"] = str(fig05_06_motor(energy_exp.braced, out / "fig06_motor_braced.png"))
    if tracking_exp is not None and tracking_exp.runs:
        figs["fig07"] = str(fig07_starts(tracking_exp, out / "fig07_starts.png"))
        if tracking_exp.runs.get("braced"):
            figs["fig08"] = str(fig08_09_tracking(tracking_exp, "braced",
                                                  out / "fig08_tracking_braced.png"))
        if _free_names(tracking_exp):
            figs["fig09"] = str(fig08_09_tracking(tracking_exp, "free",
                                                  out / "fig09_tracking_free.png"))
        free = "free_c" if "free_c" in tracking_exp.runs else (_free_names(tracking_exp)
                                                               or ["free_c"])[-1]
        if tracking_exp.runs.get("braced") or tracking_exp.runs.get(free):
            figs["fig10"] = str(fig10_configurations(tracking_exp, out / "fig10_configs.png",
                                                     free_name=free))
        figs["fig11_13"] = str(fig11_13_convergence(tracking_exp, out / "fig11_13_conv.png",
                                                    free_name=free))
    if setup:
        poses = None if isinstance(setup, bool) else setup
        figs["fig14_15"] = str(fig14_15_setup(out / "fig14_15_setup.png", poses=poses))
    if sweep_rows:
        payloads = sorted({round(float(r["payload_kg"]), 9) for r in sweep_rows})
        for m in payloads:
            num = _fig_number(m)
            key = f"fig{num}" if num is not None else f"fig16_22_M{m:g}"
            figs[key] = str(fig16_22_energy(sweep_rows, m, out / f"{key}_energy_M{m:g}.png"))
    if table_rows:
        figs["optimum"] = str(optimum_summary(table_rows, out / "optimum_summary.png"))
    return figs
