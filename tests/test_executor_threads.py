"""The thread-pool executor (bracing.sweep.executors.run_threads) and the batch call
bracing.engines.native.run_many: the same results as one run after another, bit for bit; the
executor kind chosen by the point function's mark and BRACING_EXECUTOR."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pytest

from bracing.engines import native
from bracing.errors import InvalidParameter
from bracing.experiments import optimum
from bracing.scenario import load_scenario
from bracing.simulation import Simulation
from bracing.sweep import grid, run_sweep
from bracing.sweep.executors import (
    Executor,
    call_point,
    local_kind,
    run_here,
    run_threads,
    thread_safe,
)

needs_native = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())


class Item:
    def __init__(self, key: str, value: float) -> None:
        self.key, self.value = key, value


def square(item: Item, offset: float = 0.0) -> dict[str, Any]:
    return {"y": item.value ** 2 + offset}


def slow(item: Item, started: list[str]) -> dict[str, Any]:
    started.append(item.key)
    time.sleep(0.05)
    return {"y": item.value}


def test_run_threads_yields_every_item_once_with_the_outcome_of_a_serial_call() -> None:
    items = [Item(f"k{j}", float(j)) for j in range(20)]
    got = dict((it.key, out) for it, out in run_threads(items, square, {"offset": 1.0}, 3))
    assert got == {it.key: call_point(square, it, {"offset": 1.0}) for it in items}


def test_closing_run_threads_early_cancels_the_items_not_started() -> None:
    items = [Item(f"k{j}", float(j)) for j in range(40)]
    started: list[str] = []
    outcomes = run_threads(items, slow, {"started": started}, 2)
    next(outcomes)
    outcomes.close()                       # waits for the running ones, cancels the others
    assert len(started) < len(items)
    assert threading.active_count() < 10


def test_the_executor_kind_follows_the_mark_and_the_environment(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("BRACING_EXECUTOR", raising=False)
    assert local_kind(None, optimum.evaluate_point) == "threads"   # bracing's own: marked
    assert local_kind(None, square) == "processes"                  # any other function
    assert local_kind("processes", optimum.evaluate_point) == "processes"
    monkeypatch.setenv("BRACING_EXECUTOR", "threads")
    assert local_kind(None, square) == "threads"
    monkeypatch.setenv("BRACING_EXECUTOR", "fibres")
    with pytest.raises(InvalidParameter, match=r"^BRACING_EXECUTOR: must be one of threads, "
                                               r"processes, got 'fibres'$"):
        local_kind(None, square)
    with pytest.raises(InvalidParameter, match=r"^executor: must be one of threads, processes"):
        Executor(workers=2, kind="fibres")
    monkeypatch.delenv("BRACING_EXECUTOR")

    def mine(item: Item) -> dict[str, Any]:
        return {}

    assert local_kind(None, mine) == "processes"
    assert thread_safe(mine) is mine and local_kind(None, mine) == "threads"


@needs_native
def test_sweep_points_on_threads_equal_the_same_points_one_after_another(tmp_path: Any) -> None:
    """The real point function of ``bracing sweep`` (native runs side by side in two threads):
    every row equal to a serial call's, to the bit (the run's wall time aside)."""
    points = grid((0.3, 0.5, 0.7), ((0.8, 0.5), (1.0, 0.5)), (0.0, 0.6))
    extra = {"overrides": ("duration_s=2",)}
    rows = run_sweep(points, optimum.evaluate_point, tmp_path / "s.csv", workers=2,
                     fields=optimum.FIELDS, progress=False, extra_args=extra)
    for point, row in zip(points, rows, strict=True):
        ref = call_point(optimum.evaluate_point, point, extra)
        for key in ("status", "reason", "E_star_J", "E_total_J", "rms_hand_error_m", "mean_fn_N"):
            a, b = row[key], ref[key]
            assert a == b or (a is None and b is None) or (
                isinstance(b, float) and np.isnan(b) and np.isnan(float(a))), (point.key, key)


@needs_native
def test_the_executor_runs_threads_for_bracings_point_functions(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("BRACING_EXECUTOR", raising=False)
    seen: list[str] = []

    @thread_safe
    def which(item: Item) -> dict[str, Any]:
        seen.append(threading.current_thread().name)
        return {"y": item.value}

    items = [Item(f"k{j}", float(j)) for j in range(6)]
    out = dict(run_here(items, which, {}, 2))
    assert len(out) == 6 and all(name.startswith("bracing-point") for name in seen)


@needs_native
def test_run_many_equals_runs_one_after_another_bit_for_bit() -> None:
    problems = [Simulation(load_scenario(name, ["duration_s=2"])).problem()
                for name in ("fig4_braced", "fig4_free", "ur5_table_braced", "pickup_online",
                             "planar6r_two_braces")]
    serial = [native.run(p) for p in problems]
    done: list[int] = []
    batch = native.run_many(problems, threads=2, done=done.append)
    assert done and done[-1] == len(problems) and done == sorted(done)
    for a, b in zip(serial, batch, strict=True):
        for name in ("theta", "dtheta", "i", "v", "fn", "energy_in", "losses", "brace"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
        assert (a.steps, a.evaluations, a.events) == (b.steps, b.evaluations, b.events)


@needs_native
def test_run_many_refuses_bad_input_in_one_line_before_any_run() -> None:
    pb = Simulation(load_scenario("fig4_free", ["duration_s=0.5"])).problem()
    with pytest.raises(InvalidParameter, match=r"^threads: expected an integer >= 1, got 0$"):
        native.run_many([pb], threads=0)
    with pytest.raises(InvalidParameter, match=r"^engine 'native': unknown options"):
        native.run_many([pb], threads=1, order=5)
    bad = pb.to_native()
    bad["D"] = np.ones(3)
    with pytest.raises(ValueError, match=r"problem\.D: shape \(3,\), expected \(4,\)"):
        native._native().run_many([pb.to_native(), bad], 2)
    assert native.run_many([], threads=2) == []
