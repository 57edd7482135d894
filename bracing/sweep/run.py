"""Running a sweep: :func:`run_sweep` maps a point function over the points with an executor
(:mod:`bracing.sweep.executors`: local threads or processes, or a Dask cluster) and writes one
row per finished point to the store, under a progress bar. Ctrl-C or SIGTERM cancels the pending
points and raises :class:`SweepInterrupted`.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import sys
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from bracing.errors import InvalidParameter
from bracing.errors import one_line as _one_line
from bracing.sweep.errors import SweepError, SweepInterrupted
from bracing.sweep.executors import (
    DASK_CONNECT_TIMEOUT_S,
    MAX_CONNECT_TIMEOUT_S,
    ExecutorFailure,
    Outcome,
    _terminate_workers,
    _worker_init,
    call_point,
    connect_dask,
    local_kind,
    run_dask,
    run_here,
    run_local,
)
from bracing.sweep.points import SweepPoint, _check_unique, parse_scheduler
from bracing.sweep.provenance import Provenance
from bracing.sweep.signals import Terminated, sigterm_as_interrupt
from bracing.sweep.store import ResultStore

# The executors' former private names, kept for the code that imports them from here.
_run_local = run_local
_run_dask = run_dask
_call_point = call_point
_ExecutorFailure = ExecutorFailure

__all__ = [
    "Outcome",
    "_ExecutorFailure",
    "_call_point",
    "_run_dask",
    "_run_local",
    "_terminate_workers",
    "_worker_init",
    "run_sweep",
]


def run_sweep(
    points: Sequence[SweepPoint],
    point_fn: Callable[..., Mapping[str, Any]],
    store_path: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    fields: Sequence[str],
    progress: bool = True,
    extra_args: Mapping[str, Any] | None = None,
    retry_errors: bool = False,
    provenance: Provenance | Mapping[str, Any] | None = None,
    connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S,
    executor: str | None = None,
) -> list[dict[str, Any]]:
    """Evaluate ``point_fn`` on every point not yet in the store, writing each row as it finishes.

    Args:
        points: the points, in the order of the returned rows; keys must be unique.
        point_fn: a top-level, importable function ``point_fn(point, **extra_args) -> dict``
            returning result fields and optionally ``status`` (default "ok") and ``reason``.
        store_path: the CSV store; points whose key it holds are not run again.
        workers: local workers, threads or processes by ``executor`` (default
            ``os.cpu_count()``); not with ``scheduler``.
        scheduler: ``"tcp://HOST:PORT"`` (or ``"HOST:PORT"``) of a Dask scheduler to run the
            points on instead. The cluster's workers must be able to import ``point_fn``'s
            module.
        fields: the result fields stored after :data:`BASE_COLUMNS`, fixed for the life of the
            store: the union of what ``point_fn`` may return. Missing fields are stored empty;
            other keys are not stored (with a warning).
        progress: show a progress bar (done/total, time left) on stderr.
        extra_args: keyword arguments passed to every call of ``point_fn`` (picklable).
        retry_errors: run again the points stored with status "error" (their rows are replaced).
        provenance: the settings the rows depend on (a :class:`Provenance`, or a mapping taken
            as its ``settings``); see :mod:`bracing.sweep.provenance`. A new store records them
            next to the CSV; a store with rows is resumed only under the same settings. None:
            no record (the caller vouches that the store is its own); a store that has a record
            is then refused.
        connect_timeout_s: how long to wait for the Dask scheduler [s], > 0.
        executor: the local workers' kind, ``"threads"`` or ``"processes"``; None:
            ``BRACING_EXECUTOR``, else threads for a point function marked
            :func:`~bracing.sweep.executors.thread_safe` (bracing's own) and processes for
            others (:func:`~bracing.sweep.executors.local_kind`). Processes isolate a crash in
            native code; threads start at once and need no pickling.

    Returns:
        One row per point, old and new, in the order of ``points``: ``key``, ``yd2_m``, ``yc_m``,
        ``zc_m`` [m], ``payload_kg`` [kg], ``status``, ``reason`` ("" when none), then ``fields``.

    Raises:
        InvalidParameter: bad ``workers``, ``scheduler``, ``fields``, ``provenance``,
            ``connect_timeout_s`` or repeated points.
        ProvenanceMismatch: the store was made under other settings, or records none.
        SweepError: the store is incompatible or locked, the scheduler does not answer, or the
            executor broke down (the finished rows are kept; rerunning resumes). A store that
            this call created and that got no row is deleted.
        SweepInterrupted: on Ctrl-C or SIGTERM, after cancelling the pending points.
    """
    points = list(points)
    _check_unique(points)
    extra = dict(extra_args or {})
    if scheduler is not None:
        scheduler = parse_scheduler(scheduler, name="`scheduler`")
        if workers is not None:
            raise InvalidParameter(
                "`workers` applies to the local executor; with a scheduler the cluster decides"
            )
    elif workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise InvalidParameter(f"`workers` must be an integer >= 1, got {workers!r}")
    if (
        isinstance(connect_timeout_s, bool)
        or not isinstance(connect_timeout_s, int | float)
        or not 0 < connect_timeout_s <= MAX_CONNECT_TIMEOUT_S
    ):
        raise InvalidParameter(
            f"`connect_timeout_s` must be a number of seconds > 0 and <= "
            f"{MAX_CONNECT_TIMEOUT_S:g}, got {connect_timeout_s!r}"
        )
    if scheduler is None:
        executor = local_kind(executor, point_fn)
    if provenance is not None and not isinstance(provenance, Provenance):
        provenance = Provenance(provenance)
    store = ResultStore(store_path, fields, provenance)

    with store:
        done = store.open(drop_status={"error"} if retry_errors else ())
        try:
            failures = _run_todo(
                points, point_fn, store, done, extra, fields, workers, scheduler, progress,
                connect_timeout_s, executor,
            )
        except KeyboardInterrupt:
            raise
        except BaseException:
            store.discard_if_unused()
            raise
    if failures:
        raise SweepError(
            f"{len(failures)} point(s) could not be run by the executor and were not stored "
            f"(rerun to retry them); first: {failures[0]}"
        )
    return [done[p.key] for p in points]


def _check_importable(point_fn: Callable[..., Any], extra: Mapping[str, Any]) -> None:
    """Refuse a point function that spawned worker processes could not import or unpickle."""
    main = sys.modules.get("__main__")
    if getattr(point_fn, "__module__", None) == "__main__" and not getattr(
        main, "__file__", None
    ):
        raise InvalidParameter(
            "`point_fn` is defined in an interactive session or `python -c`; the worker "
            "processes cannot import it, define it in a module"
        )
    try:
        pickle.dumps((point_fn, extra))
    except Exception as exc:
        raise InvalidParameter(
            f"`point_fn` and `extra_args` must be picklable (a top-level function of an "
            f"importable module): {_one_line(str(exc))}"
        ) from None


def _run_todo(
    points: list[SweepPoint],
    point_fn: Callable[..., Mapping[str, Any]],
    store: ResultStore,
    done: dict[str, dict[str, Any]],
    extra: dict[str, Any],
    fields: Sequence[str],
    workers: int | None,
    scheduler: str | None,
    progress: bool,
    connect_timeout_s: float,
    executor: str | None = None,
) -> list[str]:
    """Run the points missing from ``done``, append their rows, add them to ``done``; return
    the messages of the points the executor could not run."""
    todo = [p for p in points if p.key not in done]
    if todo and scheduler is None:
        _check_importable(point_fn, extra)
    # connect before the progress bar appears: a wrong address is one line and nothing else
    client = connect_dask(scheduler, connect_timeout_s) if todo and scheduler else None
    from tqdm import tqdm

    n_total = len(points)
    not_ok = sum(1 for p in points if p.key in done and done[p.key]["status"] != "ok")
    failures: list[str] = []
    unknown_warned: set[str] = set()
    bar = tqdm(
        total=n_total,
        initial=n_total - len(todo),
        desc="sweep",
        unit="pt",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
        smoothing=0.1,
        postfix=f"{not_ok} not ok" if not_ok else None,
    )
    outcomes: Iterator[tuple[SweepPoint, Outcome]] = iter(())
    with sigterm_as_interrupt() as signals:
        try:
            if todo and scheduler is not None:
                outcomes = run_dask(todo, point_fn, extra, scheduler, client=client)
            elif todo:
                n_workers = min(workers or os.cpu_count() or 1, len(todo))
                outcomes = run_here(todo, point_fn, extra, n_workers, executor)
            for point, outcome in outcomes:
                if isinstance(outcome, ExecutorFailure):
                    failures.append(f"{point.key}: {outcome.message}")
                    continue
                extra_keys = set(outcome) - set(fields) - {"status", "reason"} - unknown_warned
                if extra_keys:
                    unknown_warned |= extra_keys
                    warnings.warn(
                        f"the point function returned fields outside `fields`, not stored: "
                        f"{sorted(extra_keys)}",
                        stacklevel=3,
                    )
                done[point.key] = store.append(point, outcome)
                if done[point.key]["status"] != "ok":
                    not_ok += 1
                    bar.set_postfix_str(f"{not_ok} not ok", refresh=False)
                bar.update(1)
        except KeyboardInterrupt as exc:
            raise _interrupted(points, done, store, exc) from None
        except SweepError:
            if signals.terminated:  # workers killed by the same SIGTERM as this process
                raise _interrupted(points, done, store, Terminated()) from None
            raise
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()  # stops the executor: waits when finished, cancels otherwise
            if client is not None:  # closed by run_dask, unless it never started
                with contextlib.suppress(Exception):
                    client.close()
            bar.close()
    if signals.terminated:  # during the clean-up of a finished sweep: still asked to stop
        raise _interrupted(points, done, store, Terminated())
    return failures


def _interrupted(
    points: Sequence[SweepPoint],
    done: Mapping[str, Any],
    store: ResultStore,
    exc: KeyboardInterrupt,
) -> SweepInterrupted:
    signal_name = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
    saved = sum(1 for p in points if p.key in done)
    return SweepInterrupted(saved, len(points), store.path, signal_name)
