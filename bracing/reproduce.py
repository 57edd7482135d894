"""Every experiment of the paper's Sec. 4, one call: figures, ``results.json`` and a report that
sets each number the paper quotes beside ours."""

from __future__ import annotations

import contextlib
import importlib
import json
import multiprocessing as mp
import signal
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bracing import outputs
from bracing.experiments.beyond import run_beyond
from bracing.experiments.energy import EnergyExperiment, run_energy
from bracing.experiments.optimum import FIELDS, evaluate_point, setup_poses
from bracing.experiments.tracking import STARTS, TrackingExperiment, run_tracking
from bracing.paper import CENTERS, PAYLOADS_KG, YD2_M


@dataclass(frozen=True)
class ReproduceSettings:
    """How much to run.

    Attributes:
        quick: reduced settings (for tests and notebooks).
        starts: indices (0-based) of the Fig. 7 starts to run.
        tracking_duration_s: length of the tracking runs [s].
        yd2_values: brace positions of the sweep [m].
        centers: circle centres of the sweep [m].
        payloads: payload masses of the sweep [kg].
        sweep_duration_s: T of E*(T) [s].
        workers: processes (None: every core).
        engine: ``native`` or ``python`` (None: the default of :mod:`bracing.engines`).
    """

    quick: bool
    starts: tuple[int, ...]
    tracking_duration_s: float
    yd2_values: tuple[float, ...]
    centers: tuple[tuple[float, float], ...]
    payloads: tuple[float, ...]
    sweep_duration_s: float
    workers: int | None = None
    engine: str | None = None

    @classmethod
    def full(cls, workers: int | None = None, engine: str | None = None) -> ReproduceSettings:
        return cls(False, tuple(range(9)), 30.0, YD2_M, tuple(CENTERS.values()), PAYLOADS_KG,
                   30.0, workers, engine)

    @classmethod
    def quick_settings(cls, workers: int | None = None,
                       engine: str | None = None) -> ReproduceSettings:
        return cls(True, (0, 1, 4), 10.0, (0.3, 0.4, 0.5, 0.6, 0.7, 0.8), (CENTERS["A"],),
                   (0.0, 0.6, 1.2), 15.0, workers, engine)


def _stage(msg: str) -> None:
    sys.stderr.write(f"[bracing reproduce] {msg}\n")
    sys.stderr.flush()


def run_sweep_stage(settings: ReproduceSettings, store: Path, progress: bool) -> list[dict]:
    from bracing.engines import resolve
    from bracing.sweep import grid, run_sweep
    from bracing.sweep.provenance import sweep_provenance

    points = grid(settings.yd2_values, settings.centers, settings.payloads)
    overrides = (f"duration_s={settings.sweep_duration_s}",)
    engine = resolve(settings.engine)
    return run_sweep(points, evaluate_point, store, workers=settings.workers,
                     fields=FIELDS, progress=progress,
                     extra_args={"scenario": "fig16_base", "overrides": overrides,
                                 "engine": engine},
                     provenance=sweep_provenance("fig16_base", overrides, engine=engine,
                                                 point_fn=evaluate_point))


def reproduce(out_dir: str | Path, settings: ReproduceSettings, progress: bool = True,
              *, flag: str = "out_dir") -> dict[str, Any]:
    """Run everything and write figures, ``results.json`` and ``report.md`` into ``out_dir``.

    The sweep store (``sweep.csv``) is kept next to ``out_dir`` while running so that an
    interrupted reproduction resumes its sweep; the folder itself appears only when complete,
    with the manifest of its files. ``out_dir`` must be new, empty or an earlier
    reproduction's (:func:`bracing.outputs.check_folder`; ``flag`` names it in messages).
    """
    from bracing import plots
    from bracing.plots_beyond import all_beyond_figures
    from bracing.report import write_report
    from bracing.sweep import optimum_table

    out = Path(out_dir)
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    store = out.resolve().parent / f".{out.name}.sweep-{'quick' if settings.quick else 'full'}.csv"
    with outputs.write_folder(out, outputs.REPRODUCTION, flag) as tmp, \
            _side_process(settings.workers) as side:
        if side is not None:   # its start-up (an interpreter, matplotlib) beside the runs
            side.submit(importlib.import_module, "bracing.plots")
        _stage("energy, Fig. 3-6: braced and free 30 s runs")
        t0 = time.perf_counter()
        en: EnergyExperiment = run_energy(workers=settings.workers, progress=progress,
                                          engine=settings.engine)
        timings["energy_s"] = time.perf_counter() - t0

        starts = tuple(STARTS[k] for k in settings.starts)
        _stage(f"tracking, Fig. 7-13: {len(starts)} starts x (braced + 3 free gain sets)")
        t0 = time.perf_counter()
        tr: TrackingExperiment = run_tracking(
            starts, (f"duration_s={settings.tracking_duration_s}",), settings.workers, progress,
            engine=settings.engine)
        timings["tracking_s"] = time.perf_counter() - t0

        n_pts = len(settings.yd2_values) * len(settings.centers) * len(settings.payloads)
        _stage(f"bracing-position optimisation, Fig. 14-22: {n_pts} runs")
        t0 = time.perf_counter()
        rows = run_sweep_stage(settings, store, progress)
        poses = setup_poses()   # the initial arms of Fig. 14-15
        timings["sweep_s"] = time.perf_counter() - t0
        table = optimum_table(rows)

        _stage("beyond the paper: the fair free baseline (with gravity compensation) and "
               "online bracing")
        t0 = time.perf_counter()
        by = run_beyond(settings.workers, progress, settings.engine, settings.quick,
                        reuse={"fig4_braced": en.braced, "fig4_free": en.free})
        timings["beyond_s"] = time.perf_counter() - t0

        _stage("figures, replay, report")
        t0 = time.perf_counter()
        # the tracking and sweep figures (Fig. 7-13, 16-22, the optimum summary: two thirds of
        # the drawing) in the side process while this one draws the others and the replay
        later = (side.submit(plots.all_figures, tmp, None, tr, rows, table, setup=False)
                 if side is not None else None)
        figs = (plots.all_figures(tmp, en, setup=poses) if later is not None else
                plots.all_figures(tmp, en, tr, rows, table, setup=poses))
        figs.update({k: str(tmp / v) for k, v in all_beyond_figures(tmp, by).items()})
        replay_name = _write_replay(tmp, tr)
        if later is not None:
            figs.update(later.result())
        timings["figures_s"] = time.perf_counter() - t0
        timings["total_s"] = time.perf_counter() - t_all
        results: dict[str, Any] = {
            "energy": en.results(),
            "convergence": tr.convergence_rows(),
            "sweep": table,
            "sweep_grid": rows,
            "beyond": by.results(),
            "settings": {
                "quick": settings.quick,
                "starts": [list(s) for s in starts],
                "tracking_duration_s": settings.tracking_duration_s,
                "sweep_duration_s": settings.sweep_duration_s,
                "yd2_values_m": list(settings.yd2_values),
                "centers_m": [list(c) for c in settings.centers],
                "payloads_kg": list(settings.payloads),
                "wall_times_s": timings,
            },
            "assumptions": _assumptions(),
        }
        (tmp / "results.json").write_text(json.dumps(_jsonable(results), indent=2) + "\n")
        write_report(results, figs, tmp, replay_name)
    from bracing.sweep.provenance import provenance_path

    store.unlink(missing_ok=True)
    provenance_path(store).unlink(missing_ok=True)
    _stage(f"done in {timings['total_s']:.1f} s: {out / 'report.md'}")
    return results


@contextlib.contextmanager
def _side_process(workers: int | None) -> Iterator[ProcessPoolExecutor | None]:
    """One worker process (forkserver: it starts clean, without this process's threads) for
    drawing beside this process, or None where ``workers`` asks for one process only."""
    from bracing.experiments.common import default_workers

    if (default_workers() if workers is None else workers) <= 1:
        yield None
        return
    # Ctrl-C reaches the whole process group: this process stops, the side one finishes its
    # figure (the folder is then removed whole) and ends without a traceback of its own
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("forkserver"),
                             initializer=signal.signal,
                             initargs=(signal.SIGINT, signal.SIG_IGN)) as pool:
        yield pool


def _write_replay(folder: Path, tr: TrackingExperiment) -> str:
    """Side-by-side meshcat replay of start 1, braced and free (gain set c); the file name."""
    from bracing.replay import as_replay_run, write_html

    runs = [as_replay_run(tr.runs["braced"][0], label="braced (start 1)"),
            as_replay_run(tr.runs["free_c"][0], label="free, gains (c)")]
    name = "replay_start1.html"
    write_html(runs, folder / name)
    return name


def _assumptions() -> dict[str, Any]:
    from bracing.scenario import load_scenario

    sc = load_scenario("fig4_braced")
    return {
        "friction_K": sc.braces[0].friction_K,
        "Km": "k * Kt", "Jm": "k^2 * Im", "Dm": "k^2 * dm", "Kv": "R / Km",
        "E_star_T_s": 30.0, "E_star_start_s": sc.numerics.energy_start_s,
        "slip_width_mps": sc.numerics.slip_width_mps,
        "baumgarte": [sc.numerics.baumgarte_alpha, sc.numerics.baumgarte_beta],
        "payload": "point mass at the hand",
        "doc": "docs/assumptions.md",
    }


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
