"""Figures of the section "beyond the paper" of the report: the fair free baseline, online
bracing and the seek (:mod:`bracing.experiments.beyond`). Same conventions as
:mod:`bracing.plots`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bracing.metrics import energy, hand_error
from bracing.plots import BRACED_COLOR, FREE_COLOR, PathLike, _figure, _save

if TYPE_CHECKING:
    from bracing.experiments.beyond import BeyondExperiment

GC_COLOR = "tab:green"
SEEK_COLOR = "tab:purple"
TITLES = {"planar4r": "paper's arm, Fig. 4 task", "ur5": "UR5, forearm on a table"}


def fair_baseline(exp: BeyondExperiment, path: PathLike) -> Path:
    """E(t) and the hand error e(t) of braced, free (Eq. 31) and free with gravity
    compensation, per arm."""
    arms = list(exp.triples)
    fig = _figure(10.0, 3.3 * len(arms))
    axs = fig.subplots(len(arms), 2, squeeze=False)
    labels = ("braced (Eq. 25)", "free (Eq. 31)", "free + g(q)")
    colors = (BRACED_COLOR, FREE_COLOR, GC_COLOR)
    for row, arm in zip(axs, arms, strict=True):
        for res, label, color in zip(exp.triples[arm], labels, colors, strict=True):
            E = energy(res)
            row[0].plot(res.t, E / 1e3, color=color, lw=1.4,
                        label=f"{label}: {E[-1] / 1e3:.3g} kJ")
            row[1].plot(res.t, 1e3 * hand_error(res), color=color, lw=1.0, label=label)
        row[0].set(title=f"{TITLES.get(arm, arm)}: E(t) of Eq. 30", xlabel="t [s]",
                   ylabel="E [kJ]")
        row[0].legend(fontsize=8)
        row[1].set(title="hand error e(t) of Eq. 32", xlabel="t [s]", ylabel="e [mm]",
                   yscale="log")
        row[1].legend(fontsize=8)
    fig.suptitle("Beyond the paper: what bracing saves against a free arm that holds its weight")
    return _save(fig, path)


def online_bracing(exp: BeyondExperiment, path: PathLike) -> Path:
    """pickup_online against its two fixed braces: E(t), the payload and its estimate, the
    elbow's position and its target, the brace force."""
    fig = _figure(10.0, 9.0)
    axs = fig.subplots(4, 1, sharex=True)
    online = exp.pickup["online"]
    styles = {"online": ("online brace (the map)", BRACED_COLOR, "-"),
              "seek": ("seek (no map)", SEEK_COLOR, "-."),
              "fixed_0.40": ("fixed at 0.40 m", FREE_COLOR, "--"),
              "fixed_0.65": ("fixed at 0.65 m", GC_COLOR, ":")}
    for name, res in exp.pickup.items():
        label, color, ls = styles.get(name, (name, "0.5", "-"))
        E = energy(res)
        axs[0].plot(res.t, E / 1e3, color=color, ls=ls, lw=1.4,
                    label=f"{label}: {E[-1] / 1e3:.3g} kJ")
        axs[2].plot(res.t, res.brace[:, 0, 1], color=color, ls=ls, lw=1.2, label=label)
        axs[3].plot(res.t, res.fn[:, 0], color=color, ls=ls, lw=1.0, label=label)
    axs[0].set(ylabel="E [kJ]", title="energy E(t) of Eq. 30")
    axs[0].legend(fontsize=8)
    axs[1].plot(online.t, online.payload_kg, color="k", lw=1.2, label="payload carried")
    axs[1].plot(online.t, online.payload_est_kg, color=BRACED_COLOR, lw=1.2, ls="--",
                label="controller's estimate")
    axs[1].set(ylabel="payload [kg]", title="payload and its estimate (momentum observer)")
    axs[1].legend(fontsize=8)
    axs[2].plot(online.t, online.brace_target[:, 0, 1], color="k", lw=0.8, ls="--",
                label="online brace target (the map)")
    if "seek" in exp.pickup:
        axs[2].plot(exp.pickup["seek"].t, exp.pickup["seek"].brace_target[:, 0, 1],
                    color=SEEK_COLOR, lw=0.8, ls=":", label="seek brace target")
    axs[2].set(ylabel="elbow y [m]", title="brace position along the floor")
    axs[2].legend(fontsize=8)
    fnd = float(online.scenario.braces[0].fn_desired_N)
    axs[3].axhline(fnd, color="k", lw=0.6)
    axs[3].set(ylabel="f_n [N]", xlabel="t [s]", title="brace force (Eq. 1)",
               ylim=(fnd - 5.0, fnd + 5.0))
    axs[3].legend(fontsize=8)
    for ax in axs:
        ax.axvline(10.0, color="0.6", lw=0.6)
    fig.suptitle("Beyond the paper: a 1 kg payload at t = 10 s, estimated, the brace moved "
                 "online")
    return _save(fig, path)


def period_power(t: np.ndarray, E: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(the middle [s], the mean power [W]) of each whole circle period of a run whose running
    energy E(t) [J] is sampled at t [s]."""
    edges = np.arange(0.0, float(t[-1]) + 1e-9, period_s)
    at = np.interp(edges, t, E)
    return edges[:-1] + period_s / 2, np.diff(at) / period_s


def seek_bracing(exp: BeyondExperiment, path: PathLike) -> Path:
    """Case A, per payload: the seek's brace target over time from both starts against the
    optimum of `bracing optimize` (top), and the mean power of each circle period against the
    run braced at that optimum from the start (bottom)."""
    payloads = sorted(exp.optimum)
    fig = _figure(10.0, 6.5)
    axs = fig.subplots(2, len(payloads), sharex=True, squeeze=False)
    for col, m in enumerate(payloads):
        top, bottom = axs[0][col], axs[1][col]
        y_opt = exp.optimum[m]
        runs = [r for r in exp.seek.values() if float(r.scenario.payload_kg) == m]
        powers: list[np.ndarray] = []
        for res, ls in zip(runs, ("-", "--", ":", "-."), strict=False):
            top.plot(res.t, res.brace_target[:, 0, 1], color=SEEK_COLOR, ls=ls, lw=1.3,
                     label=f"seek, from {res.brace_target[0, 0, 1]:.2f} m")
            tm, P = period_power(res.t, res.energy_in.sum(axis=1), res.scenario.target.period_s)
            bottom.plot(tm, P, color=SEEK_COLOR, ls=ls, marker="o", ms=3, lw=1.0,
                        label=f"seek, from {res.brace_target[0, 0, 1]:.2f} m")
            powers.append(P)
        top.axhline(y_opt, color="k", lw=0.8, ls="--", label=f"bracing optimize: {y_opt:.3f} m")
        top.axhspan(y_opt - 0.03, y_opt + 0.03, color="0.85", zorder=0, label="± 0.03 m")
        top.set(title=f"case A, {m:.1f} kg: brace target y_d2(t)", ylabel="y_d2 [m]")
        top.legend(fontsize=7)
        fixed = exp.seek_fixed[m]
        tm, P = period_power(fixed.t, fixed.energy_in.sum(axis=1), fixed.scenario.target.period_s)
        bottom.plot(tm, P, color="k", lw=1.0, ls="--", label=f"braced at {y_opt:.3f} m")
        every = np.concatenate([P, *powers])
        bottom.set(title="mean power of each circle period (Eq. 29)", xlabel="t [s]",
                   ylabel="P [W]", yscale="log",
                   ylim=(0.95 * float(np.min(every)), 1.05 * float(np.max(every))))
        bottom.legend(fontsize=7)
    fig.suptitle("Beyond the paper: the brace seeks the least energy, without a map "
                 "(estimated payload)")
    return _save(fig, path)


def all_beyond_figures(out_dir: PathLike, exp: BeyondExperiment) -> dict[str, str]:
    """The figures into ``out_dir``; their file names, keyed for the report."""
    out = Path(out_dir)
    figs = {"beyond_fair": fair_baseline(exp, out / "beyond_fair_baseline.png").name,
            "beyond_online": online_bracing(exp, out / "beyond_online_bracing.png").name}
    if exp.seek:
        figs["beyond_seek"] = seek_bracing(exp, out / "beyond_seek.png").name
    return figs



