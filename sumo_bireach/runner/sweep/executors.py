"""Where sweep runs execute: a local pool of worker processes, or Ray tasks.

libsumo holds one simulation per process, so every worker is a process that runs one task at a
time. The local pool is our own (spawned processes, one pipe each) rather than
``concurrent.futures``, because when a worker dies (a SUMO segfault, ``os._exit``, the OOM killer)
it must know WHICH task killed it: exactly that task becomes an ``error`` row, the worker is
replaced, and no other task is lost or repeated. Ray tasks run with ``max_retries=0`` for the same
reason: a crash is recorded once, not retried into the same crash.

A task is a :class:`RunTask` (a planner drives a scenario: a runs.csv row) or a
:class:`FeasibilityTask` (the scenario's feasibility search: a feasibility.csv row). Both
executors yield :class:`TaskResult` in completion order; the sweep sorts.
"""

from __future__ import annotations

import collections
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ...config import Config
from ...errors import InputError
from ..episode.rows import base_row, error_row, run_columns

if TYPE_CHECKING:
    from typing_extensions import Self

# Worker processes keep numerical libraries single-threaded: a sweep's parallelism is its
# processes, and thread-count-dependent reductions would make results depend on the machine.
_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


def _first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has none)."""
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


@dataclass(frozen=True)
class _ScenarioTask:
    """Work on one scenario: of the network at ``network_path``, index ``index``."""

    network: str  # the network's name (from meta.json), part of the scenario's seed
    network_path: str
    index: int
    root_seed: int


@dataclass(frozen=True)
class RunTask(_ScenarioTask):
    """One run: a scenario faced by one planner; its result is a runs.csv row."""

    planner: str  # a registry name, or "module:Class" for a planner outside the registry
    feasible: str = ""  # the scenario's verdict, copied into the run's row
    # for a planner that sees the truth: the search the verdict came from, if this sweep made it
    # (without it the run searches it again, with the same answer)
    plan: Any = field(default=None, compare=False, repr=False)

    @property
    def key(self) -> tuple[str, int, str]:
        return self.network, self.index, self.planner


@dataclass(frozen=True)
class FeasibilityTask(_ScenarioTask):
    """A scenario's feasibility search (the exact oracle's plan); its result is a row of
    feasibility.csv."""


Task = RunTask | FeasibilityTask


@dataclass(frozen=True)
class TaskResult:
    """A result row and the worker's CPU time for it (s, includes SUMO: libsumo is in-process);
    of a feasibility search, also its plan (without its obstacle grid), for the runs of the
    planners that see the truth."""

    task: Task
    row: dict[str, Any]
    cpu_s: float
    plan: Any = None


def resolve_planner(spec: str):
    """A planner class from a registry name, an installed planner's name or a ``module:Class``
    spec (see :func:`~sumo_bireach.planners.registry.planner_class`).

    Raises:
        InputError: unknown name, or a spec that cannot be imported.
    """
    from ...planners.registry import planner_class

    return planner_class(spec)


def _bare_columns(task: RunTask, config: Config) -> dict[str, Any]:
    """The columns of a run whose scenario could not even be built."""
    return run_columns(task.network, task.index, task.root_seed, task.planner, config)


def failure_row(task: Task, config: Config, message: str) -> dict[str, Any]:
    """An error row for a task that failed outside :func:`run_episode` (e.g. its worker died),
    with the scenario's own columns filled in where the scenario can be rebuilt."""
    if isinstance(task, FeasibilityTask):
        from ..episode.feasibility import feasibility_row

        return feasibility_row(task.network, task.index, task.root_seed, config, error=message)
    try:
        from ...network import cached_roadmap
        from ...scenario import generate_scenario

        rm = cached_roadmap(task.network_path, config.world)
        sc = generate_scenario(rm, task.root_seed, task.index, config)
        columns = base_row(sc, task.planner, rm, config)
    except Exception:  # noqa: BLE001 - any failure here still needs its row
        columns = _bare_columns(task, config)
    return error_row(message, columns, task.feasible)


def execute(task: Task, config: Config) -> TaskResult:
    """Run one task in this process. Never raises: a failure is an ``error`` row."""
    cpu0 = time.process_time()
    try:
        from ...network import cached_roadmap
        from ...scenario import generate_scenario
        from ..episode.loop import run_episode

        feasibility = isinstance(task, FeasibilityTask)
        plan = None
        factory = None if feasibility else resolve_planner(task.planner)
        rm = cached_roadmap(task.network_path, config.world)
        if rm.name != task.network:
            raise InputError(f"network {task.network_path} is now named {rm.name!r}, "
                             f"not {task.network!r}")
        sc = generate_scenario(rm, task.root_seed, task.index, config)
        if feasibility:
            from ..episode.feasibility import compute_feasibility

            row, plan = compute_feasibility(rm, sc, config)
        else:
            row = run_episode(rm, sc, task.planner, config, planner_factory=factory,
                              feasible=task.feasible, scenario_plan=task.plan).row
    except Exception as exc:  # noqa: BLE001 - one bad task never stops a sweep
        msg = f"{type(exc).__name__}: {exc}"
        row = failure_row(task, config, msg) if isinstance(task, FeasibilityTask) else \
            error_row(msg, _bare_columns(task, config), task.feasible)
    return TaskResult(task, row, time.process_time() - cpu0, plan)


# --task-timeout at most a week (s; 0: no limit): no run takes that long (the default is 600),
# and a much larger value overflows the clock of the pool's waits (a traceback).
TASK_TIMEOUT_MAX_S = 7 * 24 * 3600.0


def checked_timeout(task_timeout_s: float | None) -> float | None:
    """A task timeout (s) as given (None: no limit); InputError when it is not positive or
    beyond :data:`TASK_TIMEOUT_MAX_S`."""
    if task_timeout_s is not None and not task_timeout_s > 0:
        raise InputError(f"--task-timeout must be positive, got {task_timeout_s}")
    if task_timeout_s is not None and task_timeout_s > TASK_TIMEOUT_MAX_S:
        raise InputError(f"--task-timeout {task_timeout_s:g}: at most {TASK_TIMEOUT_MAX_S:g} s "
                         "(a week; 0: no limit)")
    return task_timeout_s


def _death_message(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            how = signal.Signals(-exitcode).name
        except ValueError:
            how = f"signal {-exitcode}"
    else:
        how = f"exit code {exitcode}"
    return f"worker process died while running this scenario ({how})"


# --- local pool -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Warmup:
    """Sent to a worker: import the simulation code (libsumo, the built-in planners and the
    compiled loops included) and load these networks; answered None."""

    network_paths: tuple[str, ...] = ()


def _execute_or_warm(task, config: Config):
    if isinstance(task, _Warmup):
        # the imports are the point: SUMO's library, the simulation code and every built-in
        # planner, each a one-off per process
        import libsumo  # noqa: F401

        from ...network import cached_roadmap
        from ...planners.registry import KNOWN, planner_class, warm_up_compiled
        from ..episode import loop  # noqa: F401

        for name in KNOWN:
            planner_class(name)
        warm_up_compiled()
        for p in task.network_paths:
            cached_roadmap(p, config.world)
        return None
    return execute(task, config)


def _worker_main(conn, config: Config) -> None:
    """A pool worker: receive a task, run it, send the result; exit when the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        result = _execute_or_warm(task, config)
        try:
            conn.send(result)
        except (BrokenPipeError, EOFError, OSError):  # the sweep is gone
            return


class _Worker:
    def __init__(self, ctx, config: Config, tmp_root: str) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        env = {**dict.fromkeys(_THREAD_ENV, "1"), "TMPDIR": tmp_root}
        saved = {k: os.environ.get(k) for k in env}
        os.environ.update(env)  # inherited by the spawned child
        try:
            self.proc = ctx.Process(target=_worker_main, args=(child, config), daemon=True,
                                    name="sumo-bireach-worker")
            self.proc.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child.close()
        self.task: Task | None = None
        self.started = 0.0  # time.monotonic() when it got its task

    def stop(self, timeout_s: float = 2.0) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, EOFError, OSError):
            pass
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout_s)
        self.conn.close()

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5.0)
        self.conn.close()


class LocalExecutor:
    """``jobs`` spawned worker processes, one task each at a time. Reusable across sweeps.

    The workers' TMPDIR is one temporary root of the pool's, removed when the pool closes (or
    is terminated): a worker killed in a run leaves no temporary folder behind.
    """

    name = "local"

    def __init__(self, config: Config, jobs: int, task_timeout_s: float | None = None) -> None:
        import multiprocessing

        if jobs < 1:
            raise InputError(f"--jobs must be at least 1, got {jobs}")
        self.config, self.jobs = config, jobs
        self.task_timeout_s = checked_timeout(task_timeout_s)
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []
        self._tmp_root: str | None = None
        self.restarts = 0

    @property
    def slots(self) -> int:
        return self.jobs

    def start(self) -> Self:
        if self._tmp_root is None:
            self._tmp_root = tempfile.mkdtemp(prefix="sumo-bireach-workers-")
        while len(self._workers) < self.jobs:
            self._workers.append(_Worker(self._ctx, self.config, self._tmp_root))
        return self

    def _remove_tmp_root(self) -> None:
        """The workers' temporary folders (their TMPDIR), gone with the workers: a worker killed
        in a run (a crash, --task-timeout) cannot remove its own."""
        if self._tmp_root is not None:
            shutil.rmtree(self._tmp_root, ignore_errors=True)
            self._tmp_root = None

    def warm_up(self, network_paths: Iterable[str] = ()) -> None:
        """Wait until every worker has imported the simulation code and loaded these networks
        (for benchmarks: the timed part is then the runs alone)."""
        self.start()
        msg = _Warmup(tuple(str(p) for p in network_paths))
        for w in self._workers:
            w.conn.send(msg)
        for w in self._workers:
            w.conn.recv()

    def close(self) -> None:
        for w in self._workers:
            w.stop()
        self._workers = []
        self._remove_tmp_root()

    def terminate(self) -> None:
        for w in self._workers:
            w.kill()
        self._workers = []
        self._remove_tmp_root()

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
        else:
            self.terminate()

    def run(self, tasks: Iterable[Task]) -> Iterator[TaskResult]:
        """Run tasks; yield each result as it finishes. A dead worker's task becomes an error row
        and the worker is replaced."""
        from multiprocessing.connection import wait

        self.start()
        pending = collections.deque(tasks)
        send_failures: collections.Counter = collections.Counter()
        try:
            while True:
                for i, w in enumerate(self._workers):
                    while w.task is None and pending:
                        task = pending.popleft()
                        try:
                            w.conn.send(task)
                            w.task = task
                            w.started = time.monotonic()
                        except (BrokenPipeError, EOFError, OSError):
                            # the worker died while idle: not this task's fault, try it again
                            send_failures[task] += 1
                            if send_failures[task] >= 3:
                                yield TaskResult(task, failure_row(
                                    task, self.config, "could not hand the task to a worker"), 0.0)
                            else:
                                pending.appendleft(task)
                            w = self._replace(i)
                busy = [w for w in self._workers if w.task is not None]
                if not busy:
                    return
                handles = {}
                for w in busy:
                    handles[w.conn] = w
                    handles[w.proc.sentinel] = w
                timeout = None
                if self.task_timeout_s is not None:
                    first_due = min(w.started for w in busy) + self.task_timeout_s
                    timeout = max(first_due - time.monotonic(), 0.0)
                ready = wait(list(handles), timeout)
                if not ready:  # a run has taken too long: its worker goes, the run is an error
                    now = time.monotonic()
                    for w in busy:
                        if now - w.started < self.task_timeout_s:
                            continue
                        task, w.task = w.task, None
                        result = self._collect(w)  # it may have finished just now
                        if result is not None:
                            yield result
                            continue
                        self._replace(self._workers.index(w))
                        msg = (f"run took longer than --task-timeout {self.task_timeout_s:g} s; "
                               f"its worker was killed")
                        yield TaskResult(task, failure_row(task, self.config, msg), 0.0)
                    continue
                for h in ready:
                    w = handles[h]
                    if w.task is None:  # both its handles fired; already handled
                        continue
                    result = self._collect(w)
                    if result is not None:
                        w.task = None
                        yield result
                        continue
                    task, w.task = w.task, None
                    w.proc.join(5.0)
                    msg = _death_message(w.proc.exitcode)
                    self._replace(self._workers.index(w))
                    yield TaskResult(task, failure_row(task, self.config, msg), 0.0)
        except BaseException:
            self.terminate()
            raise

    def _collect(self, w: _Worker) -> TaskResult | None:
        try:
            if w.conn.poll():
                return w.conn.recv()
        except (EOFError, OSError):
            pass
        return None

    def _replace(self, i: int) -> _Worker:
        self._workers[i].kill()
        self.restarts += 1
        self._workers[i] = _Worker(self._ctx, self.config, self._tmp_root)
        return self._workers[i]


# --- Ray ------------------------------------------------------------------------------------------


def _ray_execute(task: Task, config: Config) -> TaskResult:
    return execute(task, config)


class RayExecutor:
    """Runs tasks as Ray tasks (one CPU each) on an existing cluster or a local Ray.

    Network folders must be readable at the same path on every Ray node (a shared filesystem).
    Nodes may join while the sweep runs (the number of tasks in flight follows the cluster's
    CPUs) or die: a task lost with its node is submitted again (up to
    ``NODE_LOSS_RETRIES`` times); a task whose own worker crashed is an error row, once, never
    retried into the same crash. With ``address`` on a loopback address (a cluster started on
    this machine with ``--node-ip-address 127.0.0.x``) the driver joins the node of that
    address.
    """

    NODE_LOSS_RETRIES = 3
    RESCAN_S = 2.0

    name = "ray"

    def __init__(self, config: Config, jobs: int | None = None, address: str | None = None,
                 task_timeout_s: float | None = None) -> None:
        self.task_timeout_s = checked_timeout(task_timeout_s)
        try:
            import ray
        except ImportError:
            raise InputError("--executor ray needs Ray: pip install 'sumo-bireach[ray]'") from None
        self._ray = ray
        self.config = config
        self._owns = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "logging_level": "warning",
                                      "log_to_driver": False}
            if address:
                host = address.rsplit(":", 1)[0]
                if host.startswith("127."):
                    kwargs["_node_ip_address"] = host
                try:
                    ray.init(address=address, **kwargs)
                except (ConnectionError, RuntimeError, ValueError) as exc:
                    first = _first_line(exc)
                    raise InputError(f"--ray-address {address}: cannot join the Ray cluster "
                                     f"({first})") from None
            else:  # a new Ray of our own, never one that `ray start` left behind
                ray.init(address="local", num_cpus=jobs, **kwargs)
            self._owns = True
        self._jobs = jobs
        self._slots = self._cluster_slots()
        self._fn = ray.remote(num_cpus=1, max_retries=0)(_ray_execute)
        self._config_ref = ray.put(config)

    def _cluster_slots(self) -> int:
        cpus = int(self._ray.cluster_resources().get("CPU", 1))
        return max(1, min(cpus, self._jobs) if self._jobs else cpus)

    @property
    def slots(self) -> int:
        return self._slots

    def warm_up(self, network_paths: Iterable[str] = ()) -> None:
        pass

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
            self._owns = False

    terminate = close

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, tasks: Iterable[Task]) -> Iterator[TaskResult]:
        """Submit tasks (a bounded number in flight); yield results as they finish.

        With a task timeout only as many tasks as there are slots are in flight, so that a task
        runs from about when it is submitted; one that exceeds the limit is cancelled (its
        worker process killed) and becomes an error row.
        """
        ray = self._ray
        pending = collections.deque(tasks)
        inflight: dict[Any, tuple[Task, float]] = {}  # ref -> (task, when it was submitted)
        lost: collections.Counter = collections.Counter()  # task -> times its node died
        limit_s = self.task_timeout_s
        rescan = time.monotonic() + self.RESCAN_S
        try:
            while pending or inflight:
                if time.monotonic() >= rescan:  # nodes come and go
                    self._slots, rescan = self._cluster_slots(), time.monotonic() + self.RESCAN_S
                limit = self._slots if limit_s else 2 * self._slots
                while pending and len(inflight) < limit:
                    task = pending.popleft()
                    inflight[self._fn.remote(task, self._config_ref)] = (task, time.monotonic())
                timeout = self.RESCAN_S
                if limit_s:
                    oldest = min(t0 for _, t0 in inflight.values())
                    timeout = min(timeout, max(oldest + limit_s - time.monotonic(), 0.0))
                done, _ = ray.wait(list(inflight), num_returns=1, timeout=timeout)
                if not done and not limit_s:
                    continue
                if not done:  # a task has taken too long
                    now = time.monotonic()
                    for ref in [r for r, (_, t0) in inflight.items() if now - t0 >= limit_s]:
                        task, _ = inflight.pop(ref)
                        ray.cancel(ref, force=True)
                        msg = (f"run took longer than --task-timeout {limit_s:g} s; "
                               f"its Ray task was cancelled")
                        yield TaskResult(task, failure_row(task, self.config, msg), 0.0)
                    continue
                for ref in done:
                    task, _ = inflight.pop(ref)
                    try:
                        yield ray.get(ref)
                    except ray.exceptions.NodeDiedError:
                        # the node went away, not the run: run it elsewhere
                        lost[task] += 1
                        if lost[task] <= self.NODE_LOSS_RETRIES:
                            pending.appendleft(task)
                            continue
                        msg = f"Ray node died {lost[task]} times under this run"
                        yield TaskResult(task, failure_row(task, self.config, msg), 0.0)
                    except ray.exceptions.RayError as exc:
                        first = _first_line(exc)
                        msg = f"Ray task failed ({type(exc).__name__}): {first}"
                        yield TaskResult(task, failure_row(task, self.config, msg), 0.0)
        except BaseException:
            for ref in inflight:
                ray.cancel(ref, force=True)
            raise


def make_executor(kind: str, config: Config, jobs: int | None = None,
                  ray_address: str | None = None, task_timeout_s: float | None = None):
    """The executor for ``--executor``: ``local`` (default ``jobs`` = usable cores) or ``ray``.

    ``task_timeout_s``: a run that takes longer (wall clock) has its worker killed (local) or
    its task cancelled (Ray) and is recorded as an ``error`` row.
    """
    if kind == "local":
        return LocalExecutor(config, jobs or usable_cores(), task_timeout_s)
    if kind == "ray":
        return RayExecutor(config, jobs, ray_address, task_timeout_s)
    raise InputError(f"unknown executor {kind!r} (local, ray)")


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)
