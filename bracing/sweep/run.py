"""Running a sweep: :func:`run_sweep` and its executors, local processes or a Dask cluster.

The local executor is a ``ProcessPoolExecutor`` of ``"spawn"``-ed workers that ignore Ctrl-C and
exit when the sweep dies; the Dask executor submits one future per point. Only the parent writes
the store, one row per finished point, under a progress bar; Ctrl-C cancels the pending points
and raises :class:`SweepInterrupted`.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import sys
import threading
import uuid
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from bracing.errors import InvalidParameter
from bracing.sweep.errors import SweepError, SweepInterrupted
from bracing.sweep.points import SweepPoint, _check_unique, parse_scheduler
from bracing.sweep.store import ResultStore, _one_line

_WATCHDOG_PERIOD_S = 0.5


def _worker_init(parent_pid: int) -> None:
    """In each local worker: leave Ctrl-C to the parent and exit when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:  # the sweep was killed: do not linger as an orphan
                os._exit(1)
            threading.Event().wait(_WATCHDOG_PERIOD_S)

    threading.Thread(target=watch, name="bracing-sweep-watchdog", daemon=True).start()


def _call_point(
    point_fn: Callable[..., Mapping[str, Any]], point: SweepPoint, extra_args: Mapping[str, Any]
) -> dict[str, Any]:
    """Run one point in a worker; every exception becomes a row with status "error"."""
    try:
        result = point_fn(point, **extra_args)
    except Exception as exc:
        return {"status": "error", "reason": _one_line(f"{type(exc).__name__}: {exc}")}
    if not isinstance(result, Mapping):
        return {
            "status": "error",
            "reason": f"the point function returned {type(result).__name__}, expected a dict",
        }
    out = dict(result)
    status = out.get("status")
    out["status"] = _one_line(status) if status else "ok"
    out["reason"] = _one_line(out.get("reason") or "")
    return out


class _ExecutorFailure:
    """A point the executor could not run (not the point function's fault): it is not stored."""

    def __init__(self, message: str) -> None:
        self.message = message


Outcome = dict[str, Any] | _ExecutorFailure


def _run_local(
    todo: Sequence[SweepPoint],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    workers: int,
) -> Iterator[tuple[SweepPoint, Outcome]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    finished = False
    try:
        futures = {executor.submit(_call_point, point_fn, p, extra_args): p for p in todo}
        for future in as_completed(futures):
            try:
                outcome = future.result()
            except BrokenProcessPool:
                raise SweepError(
                    "a worker process died (killed, out of memory, or a crash in native code); "
                    "the finished points are saved, rerun the sweep to resume"
                ) from None
            yield futures[future], outcome
        finished = True
    finally:
        if finished:
            executor.shutdown(wait=True)
        else:  # Ctrl-C, an error, or the consumer stopped: do not wait for running points
            executor.shutdown(wait=False, cancel_futures=True)
            _terminate_workers(executor)


def _terminate_workers(executor: Any) -> None:
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.terminate()


def _run_dask(
    todo: Sequence[SweepPoint],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    address: str,
) -> Iterator[tuple[SweepPoint, Outcome]]:
    from distributed import Client, as_completed
    from distributed.scheduler import KilledWorker

    try:
        client = Client(address, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SweepError(
            f"cannot connect to the Dask scheduler at {address}: {_one_line(str(exc))}"
        ) from None
    futures: dict[Any, SweepPoint] = {}
    try:
        token = uuid.uuid4().hex[:8]
        for p in todo:
            future = client.submit(
                _call_point, point_fn, p, extra_args, key=f"bracing-{token}-{p.key}", pure=False
            )
            futures[future] = p
        for future in as_completed(futures, loop=client.loop):
            point = futures.pop(future)
            try:
                outcome: Outcome = future.result()
            except KilledWorker:  # the point took down its worker every time it was retried
                outcome = {
                    "status": "error",
                    "reason": "every Dask worker running this point died (KilledWorker)",
                }
            except Exception as exc:
                outcome = _ExecutorFailure(_one_line(f"{type(exc).__name__}: {exc}"))
            yield point, outcome
    finally:
        if futures:  # Ctrl-C or an error: drop what is still queued on the cluster
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
        client.close()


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
) -> list[dict[str, Any]]:
    """Evaluate ``point_fn`` on every point not yet in the store, writing each row as it finishes.

    Args:
        points: the points, in the order of the returned rows; keys must be unique.
        point_fn: a top-level, importable function ``point_fn(point, **extra_args) -> dict``
            returning result fields and optionally ``status`` (default "ok") and ``reason``.
        store_path: the CSV store; points whose key it holds are not run again.
        workers: local worker processes (default ``os.cpu_count()``); not with ``scheduler``.
        scheduler: ``"tcp://HOST:PORT"`` of a Dask scheduler to run the points on instead. The
            cluster's workers must be able to import ``point_fn``'s module.
        fields: the result fields stored after :data:`BASE_COLUMNS`, fixed for the life of the
            store: the union of what ``point_fn`` may return. Missing fields are stored empty;
            other keys are not stored (with a warning).
        progress: show a progress bar (done/total, time left) on stderr.
        extra_args: keyword arguments passed to every call of ``point_fn`` (picklable).
        retry_errors: run again the points stored with status "error" (their rows are replaced).

    Returns:
        One row per point, old and new, in the order of ``points``: ``key``, ``yd2_m``, ``yc_m``,
        ``zc_m`` [m], ``payload_kg`` [kg], ``status``, ``reason`` ("" when none), then ``fields``.

    Raises:
        InvalidParameter: bad ``workers``, ``scheduler``, ``fields`` or repeated points.
        SweepError: the store is incompatible or locked, or the executor broke down (the finished
            rows are kept; rerunning resumes).
        SweepInterrupted: on Ctrl-C, after cancelling the pending points.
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
    store = ResultStore(store_path, fields)
    unknown_warned: set[str] = set()

    with store:
        done = store.open(drop_status={"error"} if retry_errors else ())
        todo = [p for p in points if p.key not in done]
        if todo and scheduler is None:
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
        from tqdm import tqdm

        n_total = len(points)
        initial = n_total - len(todo)
        not_ok = sum(1 for p in points if p.key in done and done[p.key]["status"] != "ok")
        failures: list[str] = []
        bar = tqdm(
            total=n_total,
            initial=initial,
            desc="sweep",
            unit="pt",
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
            smoothing=0.1,
            postfix=f"{not_ok} not ok" if not_ok else None,
        )
        outcomes: Iterator[tuple[SweepPoint, Outcome]] = iter(())
        if todo and scheduler is not None:
            outcomes = _run_dask(todo, point_fn, extra, scheduler)
        elif todo:
            n_workers = min(workers or os.cpu_count() or 1, len(todo))
            outcomes = _run_local(todo, point_fn, extra, n_workers)
        try:
            for point, outcome in outcomes:
                if isinstance(outcome, _ExecutorFailure):
                    failures.append(f"{point.key}: {outcome.message}")
                    continue
                extra_keys = set(outcome) - set(fields) - {"status", "reason"} - unknown_warned
                if extra_keys:
                    unknown_warned |= extra_keys
                    warnings.warn(
                        f"the point function returned fields outside `fields`, not stored: "
                        f"{sorted(extra_keys)}",
                        stacklevel=2,
                    )
                done[point.key] = store.append(point, outcome)
                if done[point.key]["status"] != "ok":
                    not_ok += 1
                    bar.set_postfix_str(f"{not_ok} not ok", refresh=False)
                bar.update(1)
        except KeyboardInterrupt:
            raise SweepInterrupted(
                sum(1 for p in points if p.key in done), n_total, store.path
            ) from None
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()  # stops the executor: waits when finished, cancels otherwise
            bar.close()
    if failures:
        raise SweepError(
            f"{len(failures)} point(s) could not be run by the executor and were not stored "
            f"(rerun to retry them); first: {failures[0]}"
        )
    return [done[p.key] for p in points]
