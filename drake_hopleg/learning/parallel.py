"""The one executor factory: serial, local worker processes, or a Dask cluster.

`make_executor` turns the command-line options --workers / --scheduler into a
`concurrent.futures.Executor` (or None for serial, in-process evaluation):

    make_executor()                          # None: serial
    make_executor(4)                         # a ProcessPoolExecutor of 4 forked processes
    make_executor(4, "local")                # a Dask LocalCluster of 4 single-threaded workers
    make_executor(None, "tcp://host:8786")   # a running Dask scheduler

Local pools use the ``fork`` start method, so workers inherit whatever the parent built before
the call (a drop diagram, a parsed configuration...), and an optional `initializer` warms any
worker that did not.  Their workers die with the process that made the pool (even on SIGKILL)
and leave Ctrl+C to it.  Nothing here knows what the tasks compute.

No wait is unbounded: a remote scheduler must answer Dask's identity handshake within
`connect_timeout_s` (an HTTP server, a silent listener or a peer sending garbage is refused), and
`wait_futures` polls a Dask cluster while it waits, raising `ClusterError` once it has had no
worker (or no scheduler) for `no_worker_timeout_s`.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import Any

__all__ = [
    "CONNECT_TIMEOUT_S",
    "NO_WORKER_TIMEOUT_S",
    "ClusterError",
    "DaskExecutor",
    "StalledError",
    "check_scheduler",
    "finished_batches",
    "make_executor",
    "replacement_pool",
    "shutdown_now",
    "wait_futures",
]

CONNECT_TIMEOUT_S = 10.0  # s, to reach a remote scheduler and get its handshake
NO_WORKER_TIMEOUT_S = 60.0  # s, a Dask cluster without workers (or scheduler) before giving up
_POLL_S = 0.5  # s, between checks of a Dask cluster while waiting


class ClusterError(RuntimeError):
    """The cluster cannot go on: no worker, or no scheduler, for longer than allowed."""


# --- local process pools ----------------------------------------------------------------------


def _die_with_parent(parent_pid: int) -> None:
    """Makes this (worker) process end when `parent_pid` ends: PR_SET_PDEATHSIG on Linux, a
    watching thread elsewhere."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    else:
        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, daemon=True, name="parent-watch").start()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)


def _pool_initializer(parent_pid: int, initializer: Callable[..., Any] | None,
                      initargs: Sequence[Any]) -> None:
    """Runs first in every pool worker: die with the parent, ignore Ctrl+C (the parent
    handles it and stops the pool), then the caller's initializer."""
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if initializer is not None:
        initializer(*initargs)


def _process_pool(workers: int, initializer: Callable[..., Any] | None,
                  initargs: Sequence[Any]) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"),
                               initializer=_pool_initializer,
                               initargs=(os.getpid(), initializer, tuple(initargs)))


class DaskExecutor(Executor):
    """A `concurrent.futures.Executor` over a Dask client that also owns the client (and a
    LocalCluster, if it started one): `shutdown` closes them.

    Args:
        client: a connected `distributed.Client`.
        cluster: the cluster to close on shutdown (None if the client connected elsewhere).
    """

    def __init__(self, client: Any, cluster: Any = None, *,
                 no_worker_timeout_s: float = NO_WORKER_TIMEOUT_S) -> None:
        self.client = client
        self.cluster = cluster
        self.no_worker_timeout_s = float(no_worker_timeout_s)
        self._executor = client.get_executor()
        self._idle_since: float | None = None

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        return self._executor.submit(fn, *args, **kwargs)

    def _workers(self) -> int:
        """The number of workers the scheduler knows now (0 if it cannot be asked)."""
        if self.client.status != "running":
            return 0
        try:
            return len(self.client.nthreads(callback_timeout=max(1.0, 2 * _POLL_S)))
        except Exception:  # noqa: BLE001 - an unreachable scheduler counts as no workers
            return 0

    def check_cluster(self) -> None:
        """Raises ClusterError once the cluster has had no worker for no_worker_timeout_s."""
        now = time.monotonic()
        if self._workers() > 0:
            self._idle_since = None
            return
        if self._idle_since is None:
            self._idle_since = now
        elif now - self._idle_since >= self.no_worker_timeout_s:
            raise ClusterError(
                f"the Dask cluster at {self.client.scheduler.address} has had no workers (or "
                f"no scheduler) for {self.no_worker_timeout_s:g} s")

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        # Every result the callers need has arrived when they shut down; waiting for the
        # others could wait for a cluster that has lost its workers.
        del wait, cancel_futures
        with contextlib.suppress(Exception):
            self._executor.shutdown(wait=False)
        with contextlib.suppress(Exception):
            self.client.close(timeout=CONNECT_TIMEOUT_S)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=CONNECT_TIMEOUT_S)


def _check_workers(workers: int | None) -> int | None:
    if workers is not None and (
        isinstance(workers, bool) or int(workers) != workers or workers < 1
    ):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    return None if workers is None else int(workers)


def _warm_dask(executor: DaskExecutor, initializer: Callable[..., Any] | None,
               initargs: Sequence[Any]) -> DaskExecutor:
    """Runs `initializer(*initargs)` once on every worker present now (best effort: a task
    must not rely on it, so a failure only costs the warm start)."""
    if initializer is not None:
        try:
            executor.client.run(initializer, *initargs)
        except Exception:  # noqa: BLE001 - the tasks initialize lazily anyway
            pass
    return executor


def make_executor(
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    no_worker_timeout_s: float = NO_WORKER_TIMEOUT_S,
    initializer: Callable[..., Any] | None = None,
    initargs: Sequence[Any] = (),
) -> Executor | None:
    """Builds the executor for command-line options --workers / --scheduler.

    Args:
        workers: number of worker processes (None: serial unless a scheduler is given).
        scheduler: None (local processes), "local" (start a Dask LocalCluster with `workers`
            single-threaded worker processes, default os.cpu_count(), scheduler and dashboard
            on free ports), or a scheduler address "tcp://host:port" of a running Dask cluster.
        connect_timeout_s: how long a remote scheduler may take to answer the handshake [s].
        no_worker_timeout_s: how long a Dask cluster may have no worker before `wait_futures`
            gives up with ClusterError [s].
        initializer: optional warm-up ``initializer(*initargs)`` run once in every worker: the
            process pool's initializer, or `Client.run` on the Dask workers present at start.
        initargs: its (picklable) arguments.

    Returns:
        None (serial), a ProcessPoolExecutor (fork context), or a `DaskExecutor`.  Shut it down
        (or use it as a context manager) when done.

    Raises:
        ValueError: workers < 1, or workers given together with a remote scheduler.
        ConnectionError: the address does not answer as a Dask scheduler within
            connect_timeout_s.
    """
    workers = _check_workers(workers)
    initargs = tuple(initargs)
    for name, value in (("connect_timeout_s", connect_timeout_s),
                        ("no_worker_timeout_s", no_worker_timeout_s)):
        if not (isinstance(value, int | float) and 0.0 < value < float("inf")):
            raise ValueError(f"{name} must be a finite number > 0 s, got {value!r}")
    if scheduler is None:
        if workers is None:
            return None
        return _process_pool(workers, initializer, initargs)
    import distributed

    if scheduler == "local":
        cluster = distributed.LocalCluster(
            n_workers=workers if workers is not None else os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port; None would try the fixed :8787
        )
        return _warm_dask(DaskExecutor(distributed.Client(cluster), cluster,
                                       no_worker_timeout_s=no_worker_timeout_s),
                          initializer, initargs)
    if workers is not None:
        raise ValueError(
            f"workers={workers} cannot be combined with the remote scheduler {scheduler!r}: "
            "the remote cluster decides its workers"
        )
    check_scheduler(scheduler, connect_timeout_s=connect_timeout_s)
    try:
        client = distributed.Client(scheduler, timeout=connect_timeout_s)
    except (OSError, TimeoutError) as error:
        raise ConnectionError(
            f"could not connect to the Dask scheduler at {scheduler} within "
            f"{connect_timeout_s} s: {error}"
        ) from error
    return _warm_dask(DaskExecutor(client, no_worker_timeout_s=no_worker_timeout_s),
                      initializer, initargs)


def check_scheduler(scheduler: str | None, *,
                    connect_timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Checks a --scheduler value before any work: None and "local" pass; an address must look
    like "tcp://host:port" and answer Dask's identity handshake as a scheduler within
    `connect_timeout_s` (`make_executor` checks the same, so a command may check first and
    build its executors later).

    Raises:
        ValueError: not "local" and not an address.
        ConnectionError: the address does not answer as a Dask scheduler in time.
    """
    if scheduler is None or scheduler == "local":
        return
    if not isinstance(scheduler, str) or "://" not in scheduler:
        raise ValueError(
            f"scheduler must be 'local' or an address like 'tcp://host:8786', got {scheduler!r}"
        )
    _handshake(scheduler, connect_timeout_s)


def _handshake(address: str, timeout_s: float) -> None:
    """Checks, within `timeout_s`, that `address` answers Dask's identity request as a
    scheduler; a listener that never answers, an HTTP server or a peer sending garbage raises
    ConnectionError (distributed's own connect can wait forever on those)."""
    import asyncio

    async def identity() -> Any:
        from distributed.comm import connect

        comm = await connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    outcome: dict[str, Any] = {}

    def run() -> None:
        try:
            outcome["reply"] = asyncio.run(asyncio.wait_for(identity(), timeout_s))
        except BaseException as error:  # noqa: BLE001 - reported below, in the caller
            outcome["error"] = error

    # A daemon thread with its own event loop: the caller's loop (if any) is not involved, and
    # a peer that defeats wait_for cannot keep the process alive.
    thread = threading.Thread(target=run, daemon=True, name="dask-handshake")
    thread.start()
    thread.join(timeout_s + 2.0)
    reply = outcome.get("reply")
    if isinstance(reply, dict) and reply.get("type") == "Scheduler":
        return
    if thread.is_alive() or isinstance(outcome.get("error"), TimeoutError | asyncio.TimeoutError):
        why = f"no answer within {timeout_s:g} s"
    elif "error" in outcome:
        error = outcome["error"]
        why = f"{type(error).__name__}: {str(error)[:120] or 'connection failed'}"
    else:
        why = f"it answered {str(reply)[:80]!r}"
    raise ConnectionError(f"could not connect to the Dask scheduler at {address}: it is not a "
                          f"Dask scheduler or does not answer ({why})")


def wait_futures(executor: Executor | None, futures: Collection[Future], *,
                 timeout_s: float | None,
                 return_when: str = concurrent.futures.ALL_COMPLETED,
                 ) -> tuple[set[Future], set[Future]]:
    """`concurrent.futures.wait` that also watches a Dask cluster while it waits.

    Args:
        executor: the executor the futures came from (a `DaskExecutor` is polled).
        futures: the futures to wait for.
        timeout_s: the longest wait [s] (None: no limit besides the cluster's).
        return_when: FIRST_COMPLETED or ALL_COMPLETED, as for `concurrent.futures.wait`.

    Returns:
        (done, not_done), as `concurrent.futures.wait`.

    Raises:
        ClusterError: the Dask cluster had no worker (or no scheduler) for its
            `no_worker_timeout_s`.
    """
    if not isinstance(executor, DaskExecutor):
        return concurrent.futures.wait(futures, timeout=timeout_s, return_when=return_when)
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        step = _POLL_S if deadline is None else max(0.0, min(_POLL_S,
                                                             deadline - time.monotonic()))
        done, pending = concurrent.futures.wait(futures, timeout=step, return_when=return_when)
        if not pending or (done and return_when == concurrent.futures.FIRST_COMPLETED):
            executor._idle_since = None
            return done, pending
        if deadline is not None and time.monotonic() >= deadline:
            return done, pending
        executor.check_cluster()


class StalledError(TimeoutError):
    """No future finished within the wait's timeout.

    Attributes:
        pending: the unfinished futures.
        timeout_s: the timeout that passed [s].
    """

    def __init__(self, pending: set[Future], timeout_s: float | None) -> None:
        super().__init__(f"no task finished for {timeout_s:g} s ({len(pending)} unfinished)")
        self.pending = pending
        self.timeout_s = timeout_s


def finished_batches(executor: Executor | None, futures: Collection[Future], *,
                     timeout_s: float | None) -> Iterator[set[Future]]:
    """Yields the futures in the sets in which they finish (`wait_futures` with
    FIRST_COMPLETED, so a Dask cluster is watched), until none is left.

    Raises:
        StalledError: none finished for `timeout_s`; its `pending` are the unfinished futures.
        ClusterError: as `wait_futures`.
    """
    pending = set(futures)
    while pending:
        done, pending = wait_futures(executor, pending, timeout_s=timeout_s,
                                     return_when=concurrent.futures.FIRST_COMPLETED)
        if not done:
            raise StalledError(pending, timeout_s)
        yield done


def shutdown_now(executor: Executor | None) -> None:
    """Stops an executor without waiting for its running tasks: a process pool's workers (our
    own children, by pid) are killed; a Dask client (and its LocalCluster) is closed."""
    if executor is None:
        return
    if isinstance(executor, ProcessPoolExecutor):
        for process in list((getattr(executor, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                process.kill()
        executor.shutdown(wait=False, cancel_futures=True)
        return
    executor.shutdown(wait=False, cancel_futures=True)


def replacement_pool(broken: ProcessPoolExecutor) -> ProcessPoolExecutor:
    """A fresh process pool like `broken` (same size, start method and initializer), for
    replacing a pool whose worker died (`BrokenProcessPool`)."""
    # The initializer of a pool of `make_executor` is `_pool_initializer` with its arguments, so
    # the replacement's workers die with their parent too.
    return ProcessPoolExecutor(
        max_workers=getattr(broken, "_max_workers", None),
        mp_context=getattr(broken, "_mp_context", None),
        initializer=getattr(broken, "_initializer", None),
        initargs=getattr(broken, "_initargs", ()),
    )
