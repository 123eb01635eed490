"""Worker processes of the batch experiment, each keeping its own build caches.

A worker is a forked process running :func:`worker_loop` on one end of a pipe.
It keeps, in the loop's own frame (no module-level state), the controllers
(one per distinct controller/world configuration, reset before each rollout)
and the link's contention tables (one per link configuration and seed; their
content does not depend on call order, see
:func:`wifi6_link_emulator.streams.contention_tables`). So a rollout's result
is the same whichever worker runs it and whatever ran there before, while
each worker builds each solver only once.

Jobs and their answers are the picklable dataclasses of
:mod:`wifi_nmpc_bringup.batch.jobs` (:class:`~wifi_nmpc_bringup.batch.jobs.PrepareJob`,
:class:`~wifi_nmpc_bringup.batch.jobs.AttachJob`,
:class:`~wifi_nmpc_bringup.batch.jobs.RolloutJob`).

:class:`WorkerPool` hands jobs to whichever worker is free (dynamic balance,
one rollout at a time, so the progress line moves per rollout), preferring
rollouts whose controller that worker already built (fewer builds).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import json
import multiprocessing
import time
from collections import deque
from collections.abc import Iterator, Sequence
from multiprocessing.connection import Connection, wait
from typing import Any

from wifi6_link_emulator.contention import ContentionModel
from wifi6_link_emulator.streams import contention_tables
from wifi_mpc_controller.config import ControllerConfig, structure_key
from wifi_mpc_controller.controller import Controller
from wifi_nmpc_bringup.batch.jobs import (
    AttachJob,
    Job,
    Prepared,
    PrepareJob,
    RolloutDone,
    RolloutJob,
)
from wifi_nmpc_bringup.batch.loop import (
    build_controller,
    precomputable_link,
    rollout_link_outcomes,
    run_rollout,
    warm_link_tables,
)
from wifi_nmpc_bringup.config.calibration import calibrated_scenario
from wifi_nmpc_bringup.config.scenario import Scenario, scenario_from_dict
from wifi_nmpc_common.errors import WifiNmpcError

PREFETCH_DEPTH = 2
"""Jobs a worker holds at most (one running, one waiting in its pipe)."""


def tables_key(scenario: Scenario) -> str | None:
    """Identity of the link's contention tables (link configuration and seed); None if ideal."""
    if not scenario.link.enabled:
        return None
    return json.dumps([scenario.link.to_dict(), scenario.seed], sort_keys=True, default=str)


def controller_key(controller: ControllerConfig, world: dict[str, Any]) -> str:
    """Identity of a controller build: its OCP structure and the world's obstacles."""
    return json.dumps([structure_key(controller), world], sort_keys=True, default=str)


def section_controller_key(controller: dict[str, Any], world: dict[str, Any]) -> str:
    """:func:`controller_key` of a resolved scenario mapping's sections."""
    return controller_key(ControllerConfig.from_dict(controller), world)


class WorkerError(WifiNmpcError):
    """A worker process died or could not run a job."""


class WorkerCaches:
    """The builds one worker reuses between jobs (held by :func:`worker_loop`)."""

    def __init__(self) -> None:
        self.scenarios: dict[str, Scenario] = {}
        self.controllers: dict[str, Controller] = {}
        self._controller_keys: dict[int, str] = {}
        self.tables: dict[str, ContentionModel] = {}

    def scenario(self, data: dict[str, Any]) -> Scenario:
        """The validated scenario of ``data`` (parsed once)."""
        key = json.dumps(data, sort_keys=True, default=str)
        if key not in self.scenarios:
            self.scenarios[key] = scenario_from_dict(data)
        return self.scenarios[key]

    def controller(self, scenario: Scenario) -> tuple[Controller, float]:
        """The scenario's controller and the build time [s] (0: reused).

        One build per OCP structure (:func:`controller_key`): a controller built
        for another scenario with the same structure is retuned to this one's
        margins (the same answers as a new build, tested).
        """
        key = self._controller_keys.get(id(scenario))
        if key is None:  # (scenarios are parsed once, so their ids stay theirs)
            key = controller_key(scenario.controller, scenario.world.to_dict())
            self._controller_keys[id(scenario)] = key
        controller = self.controllers.get(key)
        if controller is not None:
            if controller.config != scenario.controller:
                controller.retune(scenario.controller)
            return controller, 0.0
        start = time.perf_counter()
        self.controllers[key] = build_controller(scenario)
        return self.controllers[key], time.perf_counter() - start

    def contention(self, scenario: Scenario) -> ContentionModel | None:
        """The link's contention tables for the scenario's seed (None: ideal link)."""
        key = tables_key(scenario)
        if key is None:
            return None
        if key not in self.tables:
            self.tables[key] = contention_tables(scenario.link, scenario.seed)
        return self.tables[key]


def run_job(job: Job, caches: WorkerCaches) -> Prepared | RolloutDone | None:
    """Run one job (see the module docstring) with the worker's caches."""
    if isinstance(job, AttachJob):  # tables built elsewhere: keep them, no answer
        caches.tables[job.key] = job.tables
        return None
    if isinstance(job, PrepareJob):
        start = time.perf_counter()
        scenario = caches.scenario(job.scenario)
        tables = caches.contention(scenario)
        calibrated, calibration = calibrated_scenario(scenario, tables)
        if tables is not None and precomputable_link(calibrated):
            # the rollouts' link draws do not depend on the controller: run them
            # once here; the tables stay in this worker
            link = tuple(
                rollout_link_outcomes(calibrated, rollout, tables)
                for rollout in range(calibrated.rollouts)
            )
            return Prepared(
                calibrated.to_dict(), calibration, time.perf_counter() - start, link=link
            )
        if tables is not None:
            # every table the rollouts' links will look up, built once here
            warm_link_tables(calibrated, tables)
        return Prepared(
            calibrated.to_dict(),
            calibration,
            time.perf_counter() - start,
            tables_key(scenario),
            tables,
        )
    if isinstance(job, RolloutJob):
        start = time.perf_counter()
        scenario = caches.scenario(job.scenario)
        controller, build_time = caches.controller(scenario)
        if job.link is not None:
            result = run_rollout(scenario, job.rollout, controller, link_outcomes=job.link)
        else:
            result = run_rollout(scenario, job.rollout, controller, caches.contention(scenario))
        # the whole job in the worker [s]: build, set-up, loop, metrics
        result.extra["job_wall_time"] = time.perf_counter() - start
        return RolloutDone(result, build_time)
    raise WorkerError(f"unknown job kind {type(job).__name__}: {job!r}")


_OPENBLAS_THREAD_CALLS = (
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("openblas_set_num_threads64_", "openblas_get_num_threads64_"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
)


def openblas_paths() -> list[str]:
    """Paths of the OpenBLAS libraries loaded in this process (Linux; elsewhere none)."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            return sorted({line.split()[-1] for line in maps if "openblas" in line.lower()})
    except OSError:
        return []


def _thread_calls(paths: Sequence[str]) -> list[tuple[Any, Any]]:
    """(set, get) thread-count calls of each OpenBLAS library in ``paths`` that has them."""
    calls = []
    for path in paths:
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _OPENBLAS_THREAD_CALLS:
            setter, getter = getattr(library, set_name, None), getattr(library, get_name, None)
            if setter is not None and getter is not None:
                calls.append((setter, getter))
                break
    return calls


@contextlib.contextmanager
def single_threaded_blas(paths: Sequence[str] | None = None) -> Iterator[int]:
    """Limit every loaded OpenBLAS to one thread while the block runs; yields how many.

    The workers already use every core; a BLAS call that spreads over threads
    (the channel model's matrix product) then competes with the other
    workers. The limit is set here, in the parent, *before* forking: a forked
    child starts with no BLAS threads and, with the limit inherited, never
    starts any. (Setting it in the child instead makes OpenBLAS start its
    thread pool there, and those threads spin next to the worker: measured 2.5x
    slower random draws in the first 0.1 s of every worker.) The parent's
    counts are restored afterwards. Linux only (reads ``/proc/self/maps``);
    elsewhere, or if no library exposes the calls, nothing changes. Thread
    counts do not change results.

    Args:
        paths: the libraries (None: :func:`openblas_paths`).
    """
    calls = _thread_calls(openblas_paths() if paths is None else paths)
    before = [int(getter()) for _, getter in calls]
    for setter, _ in calls:
        setter(1)
    try:
        yield len(calls)
    finally:
        for (setter, _), count in zip(calls, before, strict=True):
            setter(count)


def worker_loop(connection: Connection) -> None:
    """Body of a worker process: answer jobs until ``None`` arrives.

    Args:
        connection: this worker's end of the pipe.
    """
    caches = WorkerCaches()
    while True:
        try:
            job = connection.recv()
        except EOFError:
            return
        if job is None:
            return
        if isinstance(job, AttachJob):
            run_job(job, caches)
            continue
        try:
            connection.send(("ok", run_job(job, caches)))
        except Exception as error:  # sent back to the parent, which re-raises it
            connection.send(("error", error))


class WorkerPool:
    """``workers`` forked processes running :func:`worker_loop`; jobs go to free workers."""

    def __init__(self, workers: int) -> None:
        context = multiprocessing.get_context("fork")
        self._attachments: dict[str, Any] = {}
        self._controller_keys: dict[int, tuple[Any, str]] = {}
        self._queue: list[tuple[Any, Job]] = []
        self._connections: list[Connection] = []
        self._processes: list[Any] = []
        # BLAS limited to one thread in the forked workers (see single_threaded_blas);
        # the objects inherited by the workers are frozen out of their garbage
        # collections (which would otherwise walk, and copy on write, every
        # page of them); this process's collector is restored after forking
        self._blas = contextlib.ExitStack()
        self._blas.enter_context(single_threaded_blas())
        gc.freeze()
        try:
            for index in range(workers):
                parent_end, child_end = context.Pipe()
                process = context.Process(
                    target=worker_loop, args=(child_end,), name=f"experiment-worker-{index}"
                )
                process.start()
                child_end.close()
                self._connections.append(parent_end)
                self._processes.append(process)
        except BaseException:
            self._blas.close()
            raise
        finally:
            gc.unfreeze()

    def run(self, first_jobs: list[tuple[Any, Job]]) -> Iterator[tuple[Any, Any]]:
        """Run jobs; yield ``(tag, result)`` as they finish.

        The caller may push more jobs with :meth:`push` while iterating (e.g.
        a scenario's rollouts once its calibration is back). Each worker holds
        up to two jobs while more jobs wait than there are workers: the second
        waits in its pipe, so the worker starts it without waiting for this
        process to take the first one's result and hand out the next (the last
        jobs go one at a time, to whichever worker is free first). A job that
        needs tables shipped first is only sent to a worker waiting for work
        (a busy worker does not read its pipe, and large tables would fill it).
        """
        self._queue = list(first_jobs)
        inflight: dict[Connection, deque[Any]] = {c: deque() for c in self._connections}
        shipped: dict[Connection, set[str]] = {c: set() for c in self._connections}
        built: dict[Connection, set[str]] = {c: set() for c in self._connections}
        workers = len(self._connections)
        while self._queue or any(inflight.values()):
            for depth in (1, PREFETCH_DEPTH):
                for connection in self._connections:
                    if len(inflight[connection]) >= depth or not self._queue:
                        continue
                    if depth > 1 and len(self._queue) <= workers:
                        continue
                    others = set().union(*(built[c] for c in built if c is not connection))
                    index = self._pick(built[connection], others)
                    tag, job = self._queue[index]
                    key = self._tables_key(job)
                    ship = key is not None and key not in shipped[connection]
                    if ship and inflight[connection]:
                        continue  # busy: tables go only to a worker reading its pipe
                    del self._queue[index]
                    controller = self._controller_key(job)
                    if controller is not None:
                        built[connection].add(controller)
                    if ship and key is not None:
                        connection.send(AttachJob(key, self._attachments[key]))
                        shipped[connection].add(key)
                    connection.send(job)
                    inflight[connection].append(tag)
            busy = [c for c in self._connections if inflight[c]]
            for item in wait(busy):
                connection = next(c for c in busy if c is item)
                tag = inflight[connection][0]
                try:
                    status, payload = connection.recv()
                except EOFError as error:
                    raise WorkerError(f"a worker died while running {tag!r}") from error
                inflight[connection].popleft()
                if status == "error":
                    raise payload
                yield tag, payload

    def _tables_key(self, job: Job) -> str | None:
        """Key of the tables a rollout job needs shipped first (None: none to ship)."""
        if not isinstance(job, RolloutJob) or job.tables_key is None:
            return None
        return job.tables_key if job.tables_key in self._attachments else None

    def _controller_key(self, job: Job) -> str | None:
        """Identity of the controller a rollout job needs (None: not a rollout)."""
        if not isinstance(job, RolloutJob):
            return None
        data = job.scenario
        cached = self._controller_keys.get(id(data))
        if cached is None or cached[0] is not data:
            key = section_controller_key(data.get("controller", {}), data.get("world", {}))
            cached = (data, key)
            self._controller_keys[id(data)] = cached
        return cached[1]

    def _pick(self, own: set[str], others: set[str]) -> int:
        """Queue index of the next job for a worker holding the controllers ``own``.

        Preparations first (rollouts wait for them); then a rollout whose
        controller the worker has built; then one whose controller no other
        worker has (so two workers rarely build the same one); else the first.
        Results do not depend on which worker runs a job.
        """
        keys = [self._controller_key(job) for _, job in self._queue]
        for index, key in enumerate(keys):
            if key is None:
                return index
        for index, key in enumerate(keys):
            if key in own:
                return index
        for index, key in enumerate(keys):
            if key not in others:
                return index
        return 0

    def attach(self, key: str, value: Any) -> None:
        """Ship ``value`` to each worker once, before its first rollout job naming ``key``."""
        self._attachments[key] = value

    def push(self, tag: Any, job: Job, front: bool = False) -> None:
        """Queue one more job (during :meth:`run`)."""
        if front:
            self._queue.insert(0, (tag, job))
        else:
            self._queue.append((tag, job))

    def close(self) -> None:
        """Stop the workers (by their handles) and wait for them."""
        for connection in self._connections:
            with contextlib.suppress(BrokenPipeError, OSError):
                connection.send(None)
        for process in self._processes:
            process.join(timeout=5.0)
            if process.is_alive():
                process.terminate()
                process.join()
        for connection in self._connections:
            connection.close()
        self._blas.close()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
