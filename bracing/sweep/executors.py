"""Executors: run a point function over items on local threads or processes, or on a Dask
cluster.

The executors are generators of ``(item, outcome)`` pairs in finishing order. An *item* is any
picklable object with a ``key`` string (a :class:`~bracing.sweep.SweepPoint`, or the points of
another search); the *point function* is a top-level function of an importable module, called
as ``point_fn(item, **extra_args) -> dict`` in a worker. An outcome is the function's dict (with
``status``, default ``"ok"``, and a one-line ``reason``), an ``"error"`` row when the function
raised, or an :class:`ExecutorFailure` when the executor itself could not run the item (such an
item is not the function's fault and should not be stored).

- :func:`run_threads`: a pool of threads of this process (on one machine the default for the
  point functions marked :func:`thread_safe`, bracing's own; :func:`local_kind`): the native runs
  release the GIL, so they overlap; no interpreter start-up, no pickling.
- :func:`run_local`: a ``ProcessPoolExecutor`` of ``"spawn"``-ed workers that ignore Ctrl-C
  (the caller handles it) and exit when their parent dies. Spawn, not fork: the parent holds
  threads (tqdm's monitor, BLAS pools, Dask's event loop) and forking a threaded process can
  deadlock a child; a spawned child also receives the parent's ``sys.path``, so any function
  importable in the parent is importable in the workers.
- :func:`run_dask`: one future per item on a ``dask.distributed`` scheduler, connected within
  :data:`DASK_CONNECT_TIMEOUT_S` seconds (Dask's own default waits 30 s).
- :class:`Executor`: the choice between them for a search (``bracing optimize``, the brace
  map): local threads or processes, a Dask scheduler, or this process (a batch of one item, or one
  worker, runs here: it spares the start-up of a worker interpreter, about 1.5 s, for a 0.3 s
  run). :func:`bracing.sweep.run_sweep` uses the generators directly (:func:`run_here` for the
  local ones).

Closing the generator early (``close()``, an exception in the consumer, Ctrl-C) cancels the
pending items and stops the workers; the items already yielded are the caller's to keep.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from bracing.errors import BracingError, InvalidParameter
from bracing.errors import one_line as _one_line
from bracing.sweep.errors import SweepError
from bracing.sweep.points import parse_scheduler

#: How long :func:`run_dask` waits for the scheduler to answer [s].
DASK_CONNECT_TIMEOUT_S = 5.0
#: The longest wait for a scheduler that may be asked for [s] (ten minutes: a scheduler that
#: needs longer to answer is not going to run a sweep).
MAX_CONNECT_TIMEOUT_S = 600.0

_WATCHDOG_PERIOD_S = 0.5


class Keyed(Protocol):
    """What the executors need of an item: a ``key`` string that names it."""

    @property
    def key(self) -> str: ...


ItemT = TypeVar("ItemT", bound=Keyed)


class ExecutorFailure:
    """An item the executor could not run (not the point function's fault): it is not stored.

    Attributes:
        message: one line saying what went wrong.
    """

    def __init__(self, message: str) -> None:
        self.message = message

    def __repr__(self) -> str:
        return f"ExecutorFailure({self.message!r})"


Outcome = dict[str, Any] | ExecutorFailure


def call_point(
    point_fn: Callable[..., Mapping[str, Any]], item: Any, extra_args: Mapping[str, Any]
) -> dict[str, Any]:
    """Run one item in a worker; every exception becomes a row with status "error"."""
    try:
        result = point_fn(item, **extra_args)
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


def _worker_init(parent_pid: int) -> None:
    """In each local worker: leave Ctrl-C to the parent and exit when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:  # the sweep was killed: do not linger as an orphan
                os._exit(1)
            threading.Event().wait(_WATCHDOG_PERIOD_S)

    threading.Thread(target=watch, name="bracing-sweep-watchdog", daemon=True).start()


def run_local(
    todo: Sequence[ItemT],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    workers: int,
) -> Iterator[tuple[ItemT, Outcome]]:
    """Run ``point_fn`` on every item with ``workers`` spawned local processes.

    Raises:
        SweepError: a worker process died (killed, out of memory, a crash in native code); the
            pending items are cancelled.
    """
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
        futures = {executor.submit(call_point, point_fn, p, extra_args): p for p in todo}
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


def run_threads(
    todo: Sequence[ItemT],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    threads: int,
) -> Iterator[tuple[ItemT, Outcome]]:
    """Run ``point_fn`` on every item with a pool of ``threads`` threads of this process.

    The point functions run as they are: their Python parts share the GIL, their native runs
    (``bracing.engines.native`` releases the GIL inside a run) overlap. No interpreter start-up
    and no pickling; robots are parsed once per process and models once per text. A point
    function must not share mutable state between its calls (bracing's own do not: each run has
    its own robot model, ``bracing.stages.robot.cached_robot``). A crash in native code ends this
    process, not one worker (processes isolate it). Closing the generator early cancels the
    items not started; the ones running finish first.
    """
    from concurrent.futures import ThreadPoolExecutor, as_completed

    executor = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="bracing-point")
    try:
        futures = {executor.submit(call_point, point_fn, p, extra_args): p for p in todo}
        for future in as_completed(futures):
            yield futures[future], future.result()
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


#: the kinds of local executor: a pool of threads of this process or spawned worker processes
#: (which isolate a crash in native code, at the start-up of an interpreter each)
LOCAL_KINDS = ("threads", "processes")

F = TypeVar("F", bound=Callable[..., Any])


def thread_safe(point_fn: F) -> F:
    """Mark a point function as safe to run in threads side by side (it shares no mutable state
    between its calls): the local executors then run it on a pool of threads by default."""
    point_fn.bracing_thread_safe = True  # type: ignore[attr-defined]
    return point_fn


def local_kind(kind: str | None = None,
               point_fn: Callable[..., Any] | None = None) -> str:
    """The local executor kind: ``kind``, else the environment's ``BRACING_EXECUTOR``, else
    ``"threads"`` for a point function marked :func:`thread_safe` (bracing's own) and
    ``"processes"`` for any other.

    Raises:
        InvalidParameter: not one of :data:`LOCAL_KINDS`.
    """
    name = kind if kind is not None else os.environ.get("BRACING_EXECUTOR")
    if name is None:
        return "threads" if getattr(point_fn, "bracing_thread_safe", False) else "processes"
    if name not in LOCAL_KINDS:
        where = "executor" if kind is not None else "BRACING_EXECUTOR"
        raise InvalidParameter(f"{where}: must be one of {', '.join(LOCAL_KINDS)}, got {name!r}")
    return name


def run_here(
    todo: Sequence[ItemT],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    workers: int,
    kind: str | None = None,
) -> Iterator[tuple[ItemT, Outcome]]:
    """:func:`run_threads` or :func:`run_local` on this machine, by :func:`local_kind`."""
    if local_kind(kind, point_fn) == "threads":
        return run_threads(todo, point_fn, extra_args, workers)
    return run_local(todo, point_fn, extra_args, workers)


def _terminate_workers(executor: Any) -> None:
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.terminate()


def connect_dask(address: str, connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``, connected within
    ``connect_timeout_s`` seconds.

    Dask's own ``timeout`` bounds the TCP connection but not the handshake that follows it: a
    port that accepts and never answers (a web server, any other service) would hold
    ``Client()`` forever. So a handshake is made first, with its own deadline, in a thread of
    its own that is abandoned if it does not return; only a peer that answered it as a Dask
    server is handed to ``Client``.

    Raises:
        SweepError: the scheduler did not answer in time, or what answers is no Dask
            scheduler (one line naming the address).
    """
    import asyncio
    import time

    from distributed import Client
    from distributed.comm import connect
    from distributed.comm.addressing import parse_host_port

    deadline = time.monotonic() + connect_timeout_s
    failed = (
        f"cannot connect to the Dask scheduler at {address} within {connect_timeout_s:g} s; "
        f"check the address and that the scheduler is running"
    )
    outcome: list[BaseException | None] = []
    accepted: list[bool] = []   # the port took a plain TCP connection

    async def handshake() -> None:
        async def both() -> None:
            host, port = parse_host_port(address.removeprefix("tcp://"))
            _, writer = await asyncio.open_connection(host, port)
            accepted.append(True)
            writer.close()
            comm = await connect(address, timeout=connect_timeout_s)
            await comm.close()

        await asyncio.wait_for(both(), connect_timeout_s)

    def probe() -> None:
        try:
            asyncio.run(handshake())
            outcome.append(None)
        except BaseException as exc:  # reported to the caller's thread below
            outcome.append(exc)

    thread = threading.Thread(target=probe, name="bracing-dask-probe", daemon=True)
    thread.start()
    thread.join(connect_timeout_s + 1.0)   # the probe's own deadline ends it before this one
    exc = outcome[0] if outcome else TimeoutError()
    if accepted and isinstance(exc, (OSError, TimeoutError)):
        raise SweepError(
            f"the server at {address} accepted the connection but gave no Dask handshake "
            f"within {connect_timeout_s:g} s; is it a Dask scheduler? check the address"
        ) from None
    if isinstance(exc, (OSError, TimeoutError)):
        raise SweepError(failed) from None
    if exc is not None:   # it answered, but not as Dask does (garbage, a huge frame size, ...)
        raise SweepError(
            f"the server at {address} answered, but not as a Dask scheduler "
            f"({_one_line(f'{type(exc).__name__}: {exc}')}); check the address"
        ) from None
    try:
        return Client(address, set_as_default=False,
                      timeout=max(deadline - time.monotonic(), 0.5))
    except (OSError, TimeoutError):
        raise SweepError(failed) from None


def run_dask(
    todo: Sequence[ItemT],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    address: str,
    *,
    connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S,
    client: Any = None,
) -> Iterator[tuple[ItemT, Outcome]]:
    """Run ``point_fn`` on every item as futures on the Dask scheduler at ``address``.

    The cluster's workers must be able to import ``point_fn``'s module. An item whose every
    worker died (``KilledWorker``) gets an ``"error"`` row; other Dask failures give an
    :class:`ExecutorFailure`.

    Args:
        address: ``tcp://HOST:PORT`` (see :func:`~bracing.sweep.parse_scheduler`).
        connect_timeout_s: how long to wait for the scheduler [s], > 0.
        client: a client from :func:`connect_dask` to use instead of connecting on the first
            ``next()`` (to fail before anything else starts); it is closed at the end.

    Raises:
        SweepError: the scheduler did not answer within ``connect_timeout_s`` (raised on the
            first ``next()``, before any item is submitted).
    """
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    if client is None:
        client = connect_dask(address, connect_timeout_s)
    futures: dict[Any, ItemT] = {}
    try:
        token = uuid.uuid4().hex[:8]
        for p in todo:
            future = client.submit(
                call_point, point_fn, p, extra_args, key=f"bracing-{token}-{p.key}", pure=False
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
                outcome = ExecutorFailure(_one_line(f"{type(exc).__name__}: {exc}"))
            yield point, outcome
    finally:
        if futures:  # Ctrl-C or an error: drop what is still queued on the cluster
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
        client.close()


# --------------------------------------------------------------------------------------------
# The executor of a search: one batch of items at a time


class ExecutorError(BracingError):
    """The executor broke down (a worker died, the scheduler is unreachable)."""


@dataclass(frozen=True)
class Executor:
    """Local workers (``workers``: threads or processes, ``kind``) or a Dask scheduler
    (``scheduler``), not both.

    Attributes:
        workers: local workers, >= 1; None: the number of CPUs. With 1 every run is made in this
            process, in this thread.
        scheduler: ``tcp://HOST:PORT`` of a Dask scheduler; its workers must import ``bracing``.
        kind: ``"threads"`` or ``"processes"`` (:data:`LOCAL_KINDS`); None: by :func:`local_kind`.
    """

    workers: int | None = None
    scheduler: str | None = None
    kind: str | None = None

    def __post_init__(self) -> None:
        w = self.workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise InvalidParameter(f"--workers: expected an integer >= 1, got {w!r}")
        if self.scheduler is not None:
            object.__setattr__(self, "scheduler",
                               parse_scheduler(self.scheduler, name="--scheduler"))
            if w is not None:
                raise InvalidParameter(
                    "--workers: applies to local processes only, not with --scheduler")
        if self.kind is not None:
            local_kind(self.kind)

    def run(self, items: Sequence[Any], point_fn: Callable[..., Mapping[str, Any]],
            extra_args: Mapping[str, Any]) -> Iterator[tuple[Any, dict[str, Any]]]:
        """Yield ``(item, outcome)`` as each run finishes (in any order).

        ``point_fn(item, **extra_args)`` is a top-level function; an exception it raises, or a
        run the executor could not make, becomes an outcome with status ``error``.

        Raises:
            ExecutorError: a worker died or the scheduler does not answer.
        """
        if not items:
            return
        if self.scheduler is not None:
            outcomes: Iterator[tuple[Any, Outcome]] = run_dask(items, point_fn, extra_args,
                                                               self.scheduler)
        elif self.workers == 1 or len(items) == 1:
            outcomes = ((item, call_point(point_fn, item, extra_args)) for item in items)
        else:
            n = min(self.workers or os.cpu_count() or 1, len(items))
            outcomes = run_here(items, point_fn, extra_args, n, self.kind)
        try:
            for item, outcome in _reworded(outcomes):
                if isinstance(outcome, ExecutorFailure):
                    yield item, {"status": "error", "reason": _one_line(outcome.message)}
                else:
                    yield item, dict(outcome)
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()


def _reworded(outcomes: Iterator[tuple[Any, Any]]) -> Iterator[tuple[Any, Any]]:
    """The executors' outcomes, their errors without the advice to resume a sweep."""
    try:
        yield from outcomes
    except SweepError as exc:
        raise ExecutorError(str(exc).split("; the finished points")[0]) from None
