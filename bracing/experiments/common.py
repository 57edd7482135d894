"""Running many scenarios: in this process, or in parallel on threads (the default: the native
runs release the GIL) or processes (``BRACING_EXECUTOR=processes``), with progress."""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor, as_completed

from bracing.result import SimulationResult
from bracing.scenario import Scenario
from bracing.simulation import simulate
from bracing.sweep.executors import thread_safe


def default_workers() -> int:
    """Worker processes to use: every core of this machine."""
    return max(1, os.cpu_count() or 1)


@thread_safe
def _run(scenario: Scenario, engine: str | None = None) -> SimulationResult:
    return simulate(scenario, engine=engine)


def run_scenarios(
    scenarios: Sequence[Scenario],
    workers: int | None = None,
    label: str = "runs",
    progress: bool = True,
    on_done: Callable[[int, SimulationResult], None] | None = None,
    engine: str | None = None,
) -> list[SimulationResult]:
    """Simulate every scenario; results in input order.

    Args:
        scenarios: the scenarios.
        workers: parallel runs (1 runs here, in order); default every core. They run on
            threads of this process, or on processes with ``BRACING_EXECUTOR=processes``
            (:func:`bracing.sweep.executors.local_kind`).
        label: what the progress bar calls them.
        progress: draw a progress bar on stderr.
        on_done: called with (index, result) as each run finishes.
        engine: ``native`` or ``python`` (None: the default of :mod:`bracing.engines`).
    """
    from tqdm import tqdm

    workers = default_workers() if workers is None else workers
    out: list[SimulationResult | None] = [None] * len(scenarios)
    bar = tqdm(total=len(scenarios), desc=label, unit="run", file=sys.stderr,
               disable=not progress, leave=False)
    try:
        if workers <= 1 or len(scenarios) <= 1:
            for k, sc in enumerate(scenarios):
                out[k] = _run(sc, engine)
                if on_done:
                    on_done(k, out[k])  # type: ignore[arg-type]
                bar.update()
        else:
            from bracing.sweep.executors import local_kind

            pool: Executor
            if local_kind(None, _run) == "threads":
                pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="bracing-run")
            else:  # forkserver: children start clean (no inherited threads or meshcat servers)
                pool = ProcessPoolExecutor(max_workers=workers,
                                           mp_context=mp.get_context("forkserver"))
            with pool:
                futs = {pool.submit(_run, sc, engine): k for k, sc in enumerate(scenarios)}
                for fut in as_completed(futs):
                    k = futs[fut]
                    out[k] = fut.result()
                    if on_done:
                        on_done(k, out[k])  # type: ignore[arg-type]
                    bar.update()
    finally:
        bar.close()
    return [r for r in out if r is not None]
