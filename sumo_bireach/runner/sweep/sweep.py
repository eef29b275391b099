"""``sumo-bireach sweep``: networks × scenarios × planners in parallel; resumable and reproducible.

The work is every (network, scenario index, planner) of the request; every planner faces the same
scenarios because a scenario is a function of (network name, root seed, index) only. Results go
to ``DIR/runs.csv`` (a crash-safe journal while running, sorted when done: see ``journal.py``),
``summary.csv`` and ``table.md`` (:mod:`~sumo_bireach.runner.analysis.report`) and the
resolved ``config.toml``.

Resuming: rerunning a command skips every run already in runs.csv, except ``error`` rows, which
run again (the new row replaces the old one). A results folder belongs to
ONE config, root seed, SUMO version and package version; a sweep that differs in any of them is
refused (naming what differs) unless ``--force`` (the old files move to ``DIR/previous/``) or a
new ``--out``. Networks, scenarios and planners may change freely: more of them extend the sweep
(only the missing runs execute); fewer run nothing new, and rows already in runs.csv are kept
(results are never dropped silently; summary and table cover every row of runs.csv).
"""

from __future__ import annotations

import shutil
import sys
import time
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ...config import Config, config_from_dict, tomllib
from ...errors import InputError
from ...network import NetworkRef, find_networks
from ...outputs import atomic_write_text, check_output_dir, write_error
from ...records import RUNS_CSV, format_row, read_runs, row_key
from ..analysis.figures import REPORT_FIGURES
from ..analysis.report import SUMMARY_CSV, TABLE_MD, write_reports
from ..episode.feasibility import (
    FEASIBILITY_CSV,
    FEASIBILITY_HEADER,
    applies,
    check_oracle,
    feasibility_text,
    format_feasibility,
    read_feasibility,
)
from .executors import (
    FeasibilityTask,
    RunTask,
    checked_timeout,
    make_executor,
    resolve_planner,
    usable_cores,
)
from .journal import RunsJournal, finalize_runs
from .progress import Progress, format_duration

CONFIG_TOML = "config.toml"
PREVIOUS = "previous"
LOCK_FILE = ".sweep.lock"
EXIT_RUNS_FAILED = 3  # the sweep finished, but some of its runs are error rows
_OWN_FILES = (RUNS_CSV, FEASIBILITY_CSV, SUMMARY_CSV, TABLE_MD, CONFIG_TOML, *REPORT_FIGURES)
# Upper bounds of the request (the committed sweep is 44,400 runs, the paper's scale 444,000):
# every run is a task the sweep holds and a row of runs.csv its report reads into memory
# (about 0.25 + 2.6 kB), so a million runs already need about 3 GB.
SWEEP_RUNS_MAX = 1_000_000
# Worker processes per usable core, for workers on this machine: the runs are CPU-bound (more
# only share the cores) and every worker holds its own SUMO and planners.
JOBS_PER_CORE_MAX = 4


@dataclass(frozen=True)
class SweepRequest:
    """A checked sweep request (see :func:`run_sweep`): every (network, scenario index below
    ``scenarios``, planner) of root seed ``root_seed`` under ``config``, into ``out``, on the
    executor that ``executor_kind``/``jobs``/``ray_address``/``task_timeout_s`` describe."""

    networks: tuple[NetworkRef, ...]
    planners: tuple[str, ...]
    scenarios: int
    root_seed: int
    out: Path
    config: Config
    executor_kind: str = "local"
    jobs: int | None = None
    ray_address: str | None = None
    force: bool = False  # start over when ``out`` holds another sweep's results
    progress: bool = True  # draw progress bars on stderr
    task_timeout_s: float | None = None

    @property
    def n_runs(self) -> int:
        """How many runs the request holds (``len(self.tasks())``, without building them)."""
        return len(self.networks) * self.scenarios * len(self.planners)

    def tasks(self) -> list[RunTask]:
        """Every run of the request, by network, scenario index, then planner."""
        return [RunTask(network=n.name, network_path=str(n.path), index=i,
                        root_seed=self.root_seed, planner=p)
                for n in self.networks for i in range(self.scenarios) for p in self.planners]

    def workers(self, n_tasks: int) -> int | None:
        """The workers for ``n_tasks`` (>= 1) runs: ``jobs``, but never more than the runs
        (None: the executor's default)."""
        return min(self.jobs, n_tasks) if self.jobs is not None else None

    def new_executor(self, n_tasks: int):
        """The executor this request describes for ``n_tasks`` runs (the caller closes it)."""
        return make_executor(self.executor_kind, self.config, self.workers(n_tasks),
                             self.ray_address, self.task_timeout_s)


@dataclass
class SweepResult:
    """What a sweep did; ``cpu_s`` and ``sims`` are per planner, for this session's runs."""

    out: Path
    requested: int
    resumed: int
    ran: int
    errors: int
    wall_s: float
    rows_total: int
    table: str
    files: list[Path]
    error_rows: list[dict] = field(default_factory=list)
    cpu_s: dict[str, float] = field(default_factory=dict)
    sims: dict[str, int] = field(default_factory=dict)
    jobs: int | None = None  # the workers this session's runs had (None: not known)


def default_planners() -> list[str]:
    """Every implemented planner except the oracle reference."""
    from ...planners.registry import available

    return [p for p in available() if p != "oracle"]


def check_planners(names: Sequence[str] | None) -> list[str]:
    """The requested planners (default: every non-oracle one), each checked to exist.

    A ``module:Class`` entry names a planner class outside the registry (tests, experiments); its
    module must be importable in the worker processes too (e.g. via PYTHONPATH).
    """
    if names is not None and not list(names):
        raise InputError("--planners: no planner given (a comma-separated list of names)")
    planners = list(dict.fromkeys(names)) if names else default_planners()
    if not planners:
        raise InputError("no planner to run")
    for p in planners:
        resolve_planner(p)
    return planners


# --- results folder ---------------------------------------------------------------------------


def _old_config(out: Path) -> Config | None:
    try:
        return config_from_dict(tomllib.loads((out / CONFIG_TOML).read_text()))
    except Exception:  # noqa: BLE001 - unreadable: the message falls back to hashes
        return None


def _config_diff(old: Config, new: Config) -> list[str]:
    a, b = old.to_dict(), new.to_dict()
    return [f"{sec}.{key}: {a[sec][key]!r} -> {b[sec][key]!r}"
            for sec in b for key in b[sec] if a.get(sec, {}).get(key) != b[sec][key]]


def _differences(out: Path, rows: list[dict[str, str]], config: Config, root_seed: int,
                 sumo_ver: str, pkg_ver: str) -> list[str]:
    diffs = []
    hashes = sorted({r["config_hash"] for r in rows} - {config.hash()})
    if hashes:
        old = _old_config(out)
        detail = (_config_diff(old, config) if old is not None and old.hash() in hashes else [])
        diffs.append("config " + ("; ".join(detail) if detail else
                                  f"hash {', '.join(hashes)} -> {config.hash()}"))
    for col, now, what in (("root_seed", str(root_seed), "root seed"),
                           ("sumo_version", sumo_ver, "SUMO version"),
                           ("package_version", pkg_ver, "sumo-bireach version")):
        old_vals = sorted({r[col] for r in rows} - {now})
        if old_vals:
            diffs.append(f"{what} {', '.join(old_vals)} -> {now}")
    return diffs


def _move_to_previous(out: Path) -> Path:
    prev = out / PREVIOUS
    if prev.exists():
        shutil.rmtree(prev)
    prev.mkdir()
    for name in _OWN_FILES:
        if (out / name).exists():
            (out / name).replace(prev / name)
    return prev


def lock_results(out: Path):
    """Hold an exclusive lock on ``out`` for this process (released when it ends, even by kill -9).

    Raises:
        InputError: another sweep is writing to ``out``.
    """
    out.mkdir(parents=True, exist_ok=True)
    fh = open(out / LOCK_FILE, "a")  # noqa: SIM115 - held open for the sweep's lifetime
    try:
        import fcntl

        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except ImportError:  # pragma: no cover - no flock on this platform: no lock
        pass
    except OSError:
        fh.close()
        raise InputError(f"another sweep is writing to {out}") from None
    return fh


def prepare_results(out: Path, config: Config, root_seed: int, force: bool) -> set:
    """Make ``out`` ready for this sweep; return the keys of the runs already done.

    Raises:
        InputError: ``out`` holds results of another config / seed / version (and not ``force``).
    """
    from ... import __version__
    from ...sumo_tools import sumo_version

    out.mkdir(parents=True, exist_ok=True)
    runs = out / RUNS_CSV
    if force and any((out / n).exists() for n in _OWN_FILES):
        prev = _move_to_previous(out)
        print(f"sweep: --force: previous results moved to {prev}", file=sys.stderr)
    done: set = set()
    if runs.exists():
        table = read_runs(runs)
        rows = table.rows()
        if rows:
            diffs = _differences(out, rows, config, root_seed, sumo_version(), __version__)
            if diffs:
                raise InputError(
                    f"{out} holds results of a different sweep ({'; '.join(diffs)}); use --force "
                    f"to start over (the old results move to {out / PREVIOUS}) or a new --out")
        if table.torn_bytes:
            read_runs(runs, repair=True)
        # error rows are retried: their runs are not done
        done = {row_key(r) for r in rows if r["outcome"] != "error"}
    atomic_write_text(out / CONFIG_TOML, config.to_toml())
    return done


# --- the sweep --------------------------------------------------------------------------------


def run_sweep(networks: Sequence[NetworkRef], planners: Sequence[str], scenarios: int,
              root_seed: int, out: Path, config: Config, *, executor=None,
              executor_kind: str = "local", jobs: int | None = None,
              ray_address: str | None = None, force: bool = False,
              progress: bool = True, task_timeout_s: float | None = None) -> SweepResult:
    """Run every missing (network, scenario, planner) and write the results folder.

    ``executor`` (from :func:`make_executor`) is used and left open when given; otherwise one is
    made from ``executor_kind``/``jobs``/``ray_address``/``task_timeout_s`` and closed at the end.
    A run that exceeds ``task_timeout_s`` is an ``error`` row, like a crash.
    """
    if scenarios < 1:
        raise InputError(f"--scenarios must be at least 1, got {scenarios}")
    if root_seed < 0:
        raise InputError(f"--seed must be non-negative, got {root_seed}")
    if jobs is not None and jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    if executor_kind == "local" or ray_address is None:  # the workers run on this machine
        _check_jobs(jobs)
    checked_timeout(task_timeout_s)
    if not networks:
        raise InputError("no networks to sweep")
    planners = check_planners(planners)
    _check_runs(len(networks), scenarios, len(planners))
    check_oracle(planners, config)
    out = Path(out)
    check_output_dir(out, "--out")
    request = SweepRequest(tuple(networks), tuple(planners), scenarios, root_seed, out, config,
                           executor_kind=executor_kind, jobs=jobs, ray_address=ray_address,
                           force=force, progress=progress, task_timeout_s=task_timeout_s)
    owned = executor is None
    if owned:  # first: an executor that cannot run (no Ray, no cluster) leaves nothing behind
        executor = request.new_executor(request.n_runs)
    try:
        lock = lock_results(out)
        try:
            return _sweep(request, executor, owned)
        finally:
            lock.close()
    finally:
        if owned:
            executor.close()


def _check_jobs(jobs: int | None) -> None:
    """Refuse more workers on this machine than :data:`JOBS_PER_CORE_MAX` per usable core."""
    most = JOBS_PER_CORE_MAX * usable_cores()
    if jobs is not None and jobs > most:
        raise InputError(f"--jobs {jobs}: at most {most} worker processes on this machine "
                         f"({JOBS_PER_CORE_MAX} per usable core: the runs are CPU-bound and "
                         "every worker holds its own SUMO)")


def _check_runs(n_networks: int, scenarios: int, n_planners: int) -> None:
    """Refuse a request of more than :data:`SWEEP_RUNS_MAX` runs, before any is built."""
    runs = n_networks * scenarios * n_planners
    if runs > SWEEP_RUNS_MAX:
        raise InputError(
            f"--scenarios {scenarios}: {n_networks} network{'s' if n_networks != 1 else ''} x "
            f"{scenarios} scenarios x {n_planners} planner{'s' if n_planners != 1 else ''} "
            f"is {runs} runs, more than the {SWEEP_RUNS_MAX} of one sweep (the sweep and its "
            "report hold every run in memory)")


def _sweep(request: SweepRequest, executor, owned: bool) -> SweepResult:
    """Run the missing runs of ``request`` on ``executor`` (``owned``: made for this request
    from its runs, so its workers are counted) and write the results folder."""
    out, config, progress = request.out, request.config, request.progress
    done = prepare_results(out, config, request.root_seed, request.force)
    wanted = request.tasks()
    todo = [t for t in wanted if t.key not in done]
    resumed = len(wanted) - len(todo)
    cpu: dict[str, float] = defaultdict(float)
    sims: Counter = Counter()
    errors: list[dict] = []
    t0 = time.monotonic()
    bar = None
    try:
        if todo:
            truth = _truth_planners(todo)
            verdicts, plans = _feasibility_phase(out, todo, executor, progress, config, truth)
            todo = [replace(t, feasible=verdicts.get((t.network, t.index), ""),
                            plan=plans.get((t.network, t.index)) if t.planner in truth
                            else None) for t in todo]
        bar = Progress(len(wanted), resumed, enabled=progress)
        with RunsJournal(out / RUNS_CSV) as journal:
            if todo:
                for res in executor.run(todo):
                    _append(journal, format_row(res.row), resumed + bar.done)
                    failed = res.row["outcome"] == "error"
                    if failed:
                        errors.append(res.row)
                    cpu[res.task.planner] += res.cpu_s
                    sims[res.task.planner] += 1
                    bar.update(error=failed)
    except KeyboardInterrupt:
        saved = bar.done if bar is not None else 0
        if bar is not None:
            bar.close()
        print(f"sweep: interrupted; {saved} runs saved in {out / RUNS_CSV}; rerun the same "
              "command to continue", file=sys.stderr)
        raise
    finally:
        if bar is not None:
            bar.close()
    wall = time.monotonic() - t0
    table = finalize_runs(out / RUNS_CSV)
    rows = table.rows()
    summary_path, table_path, text = write_reports(rows, out)
    return SweepResult(out=out, requested=len(wanted), resumed=resumed, ran=len(todo),
                       errors=len(errors), wall_s=wall, rows_total=len(rows), table=text,
                       files=[out / RUNS_CSV, *([out / FEASIBILITY_CSV]
                                                 if (out / FEASIBILITY_CSV).is_file() else []),
                              summary_path, table_path, out / CONFIG_TOML],
                       error_rows=errors, cpu_s=dict(cpu), sims=dict(sims),
                       jobs=request.workers(request.n_runs) if owned and todo else None)


def _append(journal: RunsJournal, line: str, saved: int | None = None) -> None:
    """One row into ``journal``; a failed write (a full disk) stops the sweep with one line
    that says what is kept (``saved`` rows before it, when counted): whole rows, and at most a
    torn last line that the rerun drops before it runs the missing ones."""
    try:
        journal.append(line)
    except OSError as exc:
        kept = ("every finished row before it is kept" if saved is None
                else f"the {saved} finished rows before it are kept")
        raise write_error(exc, journal.path, f"{kept}; rerun the same command to continue"
                          ) from None


def _feasibility_phase(out: Path, todo: list[RunTask], executor, progress: bool,
                       config: Config, truth: set[str]
                       ) -> tuple[dict[tuple[str, int], str], dict[tuple[str, int], Any]]:
    """Make sure every scenario of ``todo`` has its feasibility verdict in feasibility.csv (one
    search per scenario, in parallel; rows that failed are tried again); returns the verdicts
    by (network, scenario index), and the plans searched now of the scenarios that a planner
    of ``truth`` (those that see the truth, :func:`_truth_planners`) is still to run: it drives
    that plan, so the sweep need not search twice."""
    if not applies(config):
        return {}, {}  # reacting traffic: the others' futures are unknown, so is feasibility
    oracle = {(t.network, t.index) for t in todo if t.planner in truth}
    plans: dict[tuple[str, int], Any] = {}
    path = out / FEASIBILITY_CSV
    known = read_feasibility(path)
    scen = {(t.network, t.index): t for t in todo}
    need = [FeasibilityTask(t.network, t.network_path, t.index, t.root_seed)
            for k, t in sorted(scen.items()) if k not in known or known[k]["error"]]
    if need:
        bar = Progress(len(need), enabled=progress, label="feasibility")
        try:
            with RunsJournal(path, FEASIBILITY_HEADER) as journal:
                for res in executor.run(need):
                    _append(journal, format_feasibility(res.row))
                    key = (res.task.network, res.task.index)
                    known[key] = {k: str(v) for k, v in res.row.items()}
                    if key in oracle and res.plan is not None:
                        plans[key] = res.plan
                    bar.update(error=bool(res.row["error"]))
        finally:
            bar.close()
        atomic_write_text(path, feasibility_text(read_feasibility(path)))
    return {k: r["feasible"] for k, r in known.items()}, plans


def _truth_planners(todo: list[RunTask]) -> set[str]:
    """The planners of ``todo`` (registry names or specs) that see the truth."""
    return {p for p in {t.planner for t in todo}
            if getattr(resolve_planner(p), "uses_oracle", False)}


def format_result(res: SweepResult, jobs_text: str) -> str:
    """The one-screen summary printed at the end of a sweep."""
    if res.ran:
        rate = res.ran / res.wall_s if res.wall_s > 0 else 0.0
        now = (f"{res.ran} run now in {format_duration(res.wall_s)} "
               f"({rate:.2f} runs/s, {jobs_text})")
    else:
        now = "nothing left to run"
    head = f"sweep: {res.requested} runs requested, {res.resumed} already done, {now}"
    lines = [head + (f"; {res.errors} errors" if res.errors else ""), "", res.table.rstrip(), ""]
    for r in res.error_rows[:3]:
        lines.append(f"error: {r['network']} #{r['scenario_index']} {r['planner']}: {r['error']}")
    if len(res.error_rows) > 3:
        lines.append(f"... and {len(res.error_rows) - 3} more errors (outcome 'error' in runs.csv)")
    names = ", ".join(p.name for p in res.files[1:])
    lines.append(f"results in {res.out}: {RUNS_CSV} ({res.rows_total} rows), {names}")
    return "\n".join(lines)


def sweep_command(paths: Sequence[str | Path], config: Config, *,
                  planners: Sequence[str] | None, scenarios: int, root_seed: int, out: Path,
                  executor_kind: str = "local", jobs: int | None = None,
                  ray_address: str | None = None, force: bool = False, progress: bool = True,
                  task_timeout_s: float | None = None) -> int:
    """``sumo-bireach sweep PATH...``: :func:`run_sweep` over the networks found in ``paths``
    (see :func:`find_networks`), then its summary printed; see the module docstring for the
    resume rules. ``jobs`` defaults to the usable cores with the local executor."""
    networks = find_networks(paths)
    if executor_kind == "local" and jobs is None:
        jobs = usable_cores()
    res = run_sweep(networks, planners, scenarios, root_seed, out, config,
                    executor_kind=executor_kind, jobs=jobs, ray_address=ray_address,
                    force=force, progress=progress, task_timeout_s=task_timeout_s)
    if res.jobs is not None:
        jobs = res.jobs  # never more workers than runs
    where = (f"{jobs} job{'s' if jobs != 1 else ''}, local" if executor_kind == "local"
             else f"ray{' at ' + ray_address if ray_address else ''}")
    print(format_result(res, where))
    return EXIT_RUNS_FAILED if res.errors else 0
