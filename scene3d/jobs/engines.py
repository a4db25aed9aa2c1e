"""Where a job's tasks run: in this process, in local worker processes, or on a Ray cluster.

An engine applies one module-level function to many tasks. Each worker process is set
up once with ``initializer(*initargs)`` (it loads assets, starts a renderer) and keeps
that state between tasks; results come back to the caller, which does all the writing,
so a worker never leaves a file behind. A worker that dies (killed, out of memory) is
replaced and its unfinished tasks run again, up to ``retries`` times. Results arrive in
any order, so a task's result must depend on the task alone.

Stopping: the caller handles SIGINT, SIGTERM and SIGHUP and kills its workers. Local
workers ignore SIGINT (a terminal's Ctrl-C reaches the whole process group, and would make
each print a traceback); SIGTERM and SIGHUP end a worker as any process (the pool itself
stops workers with SIGTERM). A worker also dies with the caller if that is killed outright
(Linux's parent-death signal; a watchdog thread elsewhere), so none outlives its job.

Ray is imported only by :class:`RayEngine` (the ``ray`` extra); the local engines need
nothing beyond the standard library.
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from scene3d.errors import STOP_SIGNALS, InputError, JobError, Scene3dError, stop_signals_blocked

ENGINES = ("local", "ray")
"""Engine names for ``scene3d generate --engine``."""

IN_FLIGHT_PER_WORKER = 4
"""Tasks handed out ahead per worker: keeps workers busy while bounding held results."""

_PR_SET_PDEATHSIG = 1
"""prctl(2)'s option setting the signal a process gets when its parent dies (linux/prctl.h)."""


class Engine(Protocol):
    """Runs ``function(task)`` for every task in worker processes set up for the job."""

    def map(self, function: Callable, tasks: list) -> list:
        """Results in task order."""
        ...

    def imap_unordered(self, function: Callable, tasks: list) -> Iterator:
        """Results as they finish."""
        ...

    def close(self, abort: bool = False) -> None:
        """Wait for the workers (or, with ``abort``, stop them) and free their state."""
        ...


class InProcessEngine:
    """One worker: this process."""

    def __init__(self, initializer: Callable, finalizer: Callable, initargs: tuple) -> None:
        initializer(*initargs)
        self.finalizer = finalizer

    def map(self, function: Callable, tasks: list) -> list:
        return [function(task) for task in tasks]

    def imap_unordered(self, function: Callable, tasks: list) -> Iterator:
        return (function(task) for task in tasks)

    def close(self, abort: bool = False) -> None:
        self.finalizer()


def _watch_parent(parent: int) -> None:
    """Exit this process as soon as its parent ``parent`` is gone (polling)."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _die_with_parent(parent: int) -> None:
    """Make this worker process die when ``parent`` (the caller) does, even by SIGKILL."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:  # it died before the signal was armed
            os._exit(1)
    else:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _worker_setup(parent: int, initializer: Callable, initargs: tuple) -> None:
    """A local worker process's start (with STOP_SIGNALS blocked, see ProcessEngine._start):
    ignore SIGINT, take the other signals again, die with ``parent``, then set up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    _die_with_parent(parent)
    initializer(*initargs)


class _NumberedEngine:
    """map and imap_unordered over ``_run``, which yields (task number, result) as tasks finish."""

    def _run(self, function: Callable, numbered: list[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def map(self, function: Callable, tasks: list) -> list:
        results = dict(self._run(function, list(enumerate(tasks))))
        return [results[i] for i in range(len(tasks))]

    def imap_unordered(self, function: Callable, tasks: list) -> Iterator:
        return (result for _, result in self._run(function, list(enumerate(tasks))))


class ProcessEngine(_NumberedEngine):
    """Spawned local worker processes; a pool whose worker died is rebuilt and its unfinished
    tasks resubmitted (``retries`` times per job)."""

    def __init__(self, initializer: Callable, initargs: tuple, workers: int, retries: int = 2) -> None:
        self.initializer, self.initargs, self.workers = initializer, initargs, workers
        self.retries_left = retries
        self.pool = self._start()

    def _start(self) -> concurrent.futures.ProcessPoolExecutor:
        # processes started with the stop signals blocked keep them so: a worker until
        # _worker_setup (no Ctrl-C traceback in its first moments), multiprocessing's
        # resource tracker (started by the pool) for good, so that a SIGHUP sent to the
        # whole process group does not kill it (it ignores SIGINT and SIGTERM itself)
        with stop_signals_blocked():
            return concurrent.futures.ProcessPoolExecutor(
                self.workers,
                multiprocessing.get_context("spawn"),
                _worker_setup,
                (os.getpid(), self.initializer, self.initargs),
            )

    def _run(self, function: Callable, numbered: list[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        """(number, result) pairs as tasks finish, rebuilding the pool when a worker dies."""
        waiting = list(reversed(numbered))
        running: dict[concurrent.futures.Future, tuple[int, Any]] = {}
        while waiting or running:
            broken: BrokenProcessPool | None = None
            while waiting and len(running) < self.workers * IN_FLIGHT_PER_WORKER and broken is None:
                number, task = waiting.pop()
                try:
                    with stop_signals_blocked():  # a submit may start a worker process
                        running[self.pool.submit(function, task)] = (number, task)
                except BrokenProcessPool as error:
                    waiting.append((number, task))
                    broken = error
            finished = (
                ()
                if broken is not None
                else concurrent.futures.wait(running, return_when="FIRST_COMPLETED")[0]
            )
            for future in finished:
                number, task = running.pop(future)
                if isinstance(future.exception(), BrokenProcessPool):
                    broken = future.exception()
                    waiting.append((number, task))
                else:
                    yield number, future.result()
            if broken is not None:
                waiting.extend(running.values())
                running.clear()
                self._restart(broken)

    def _restart(self, cause: BrokenProcessPool) -> None:
        if self.retries_left == 0:
            raise JobError("worker processes", f"a worker died too often (killed or out of memory?): {cause}")
        self.retries_left -= 1
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.pool = self._start()

    def close(self, abort: bool = False) -> None:
        if abort:  # workers hold nothing worth a clean exit
            for process in list((getattr(self.pool, "_processes", None) or {}).values()):
                process.kill()
        self.pool.shutdown(wait=True, cancel_futures=abort)


_RAY_JOB: str | None = None
"""The job a Ray worker process was last set up for."""


def _ray_task(job: str, initializer: Callable, initargs: tuple, function: Callable, task: Any) -> Any:
    """Run ``function(task)`` in a Ray worker, setting the worker up first if the job is new."""
    global _RAY_JOB
    if job != _RAY_JOB:
        initializer(*initargs)
        _RAY_JOB = job
    return function(task)


class RayEngine(_NumberedEngine):
    """Tasks on a Ray cluster: a new local one with ``workers`` CPUs, or the one at ``address``
    (``auto`` finds a running one). Scene and object paths must be readable on every node;
    results return to this process, so the output folder need not be shared.

    A task whose worker dies runs again (``retries`` times); an OSError in a task (a
    node's file system) is retried too.
    """

    def __init__(
        self,
        initializer: Callable,
        initargs: tuple,
        workers: int,
        address: str | None = None,
        retries: int = 3,
    ) -> None:
        try:
            import ray
        except ImportError:
            raise InputError("--engine ray", "Ray is not installed (pip install 'scene3d[ray]')") from None
        self.ray = ray
        self.started_here = not ray.is_initialized()
        if self.started_here:
            try:
                ray.init(
                    address=address,
                    num_cpus=workers if address is None else None,
                    include_dashboard=False,
                    logging_level="ERROR",
                    log_to_driver=False,
                    configure_logging=True,
                )
            except ConnectionError as error:
                raise InputError(address or "ray", f"cannot connect to the Ray cluster ({error})") from None
        self.in_flight = max(1, int(ray.cluster_resources().get("CPU", workers))) * IN_FLIGHT_PER_WORKER
        self.remote = ray.remote(max_retries=retries, retry_exceptions=[OSError])(_ray_task)
        self.setup = (uuid.uuid4().hex, ray.put(initializer), ray.put(initargs))
        self.pending: list = []

    def _run(self, function: Callable, numbered: list[tuple[int, Any]]) -> Iterator[tuple[int, Any]]:
        waiting = iter(numbered)
        numbers: dict = {}

        def submit(count: int) -> None:
            for number, task in itertools.islice(waiting, count):
                numbers[self.remote.remote(*self.setup, function, task)] = number

        submit(self.in_flight)
        while numbers:
            self.pending = list(numbers)
            (ready,), _ = self.ray.wait(self.pending, num_returns=1)
            number = numbers.pop(ready)
            yield number, self._result(ready)
            submit(1)
        self.pending = []

    def _result(self, ref: Any) -> Any:
        ray = self.ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as error:
            if isinstance(error.cause, Scene3dError):
                raise error.cause from None
            raise
        except ray.exceptions.RayError as error:
            raise JobError("ray", f"a task failed on every try ({type(error).__name__})") from None

    def close(self, abort: bool = False) -> None:
        if abort:
            for ref in self.pending:
                self.ray.cancel(ref, force=True)
        if self.started_here:
            self.ray.shutdown()


def make_engine(
    name: str,
    initializer: Callable,
    finalizer: Callable,
    initargs: tuple,
    workers: int,
    address: str | None = None,
) -> Engine:
    """The engine called ``name`` (see ENGINES) with ``workers`` worker processes."""
    if name == "ray":
        return RayEngine(initializer, initargs, workers, address)
    if address is not None:
        raise InputError("--address", "only the ray engine connects to a cluster")
    if workers == 1:
        return InProcessEngine(initializer, finalizer, initargs)
    return ProcessEngine(initializer, initargs, workers)
