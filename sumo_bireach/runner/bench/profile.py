"""``sumo-bireach bench profile``: where one simulation's time goes, per planning step and part.

Every planner runs the same episodes as ``bench sweep`` (its networks, scenarios 0..n-1 of root
seed 0), in this process, one after another, with timing wrappers installed around the loop's
collaborators and the planners' named steps for the duration of the profile (and removed
after it): SUMO's step and the world read, the ego's measurement and the contact check, the
visibility polygon, the rest of the observation, each planner's ``plan()`` and the functions it
is made of. Before each planner the process-wide caches are emptied (the road maps stay
loaded), so that each pays its own per-route work, as in ``bench sweep``'s fresh workers. Each
part's time is its own: what a wrapped function spends in another wrapped one
is that one's part, so the parts of one planner add up to its whole episodes (the part
``episode, rest`` is what no wrapper claims: the scenario check, the row, Python's loop).

The clock is the process's CPU time (``time.process_time_ns``, SUMO included: libsumo runs
in-process), as ``bench sweep``'s core-seconds; a wrapper costs about a microsecond a call,
which lands in the parts it wraps. Reported per planner and part: ms per planning step (per
episode parts such as SUMO's start are spread over the episode's steps), calls per step and
the share of the total. The *floor* is the sum of the parts every planner pays (SUMO,
world read, measurement, contact check, visibility, observation, the loop): no planner can
cost less than it.
"""

from __future__ import annotations

import functools
import gc
import importlib
import json
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ... import caches
from ...config import Config
from ...errors import BireachError, InputError
from ...network import cached_roadmap
from ...planners.registry import KNOWN, planner_class, warm_up_compiled
from ...scenario import generate_scenario
from ..sweep.sweep import NetworkRef, find_networks
from .sweep import ROOT_SEED, bench_networks

SCENARIOS = 3
PACKAGE = "sumo_bireach"
EPISODE = "episode, rest"
# (part, where): a function by module and name (every module of the package that imported
# it under that name gets the wrapper), or a method by module, class and name. Floor parts
# first, in loop order; then the planners' parts, which appear only where they are called.
FLOOR_PARTS: tuple[tuple[str, str], ...] = (
    ("sumo start, close", "sumo_bireach.sim.session:SumoSession.start"),
    ("sumo start, close", "sumo_bireach.sim.session:SumoSession.close"),
    ("sumo step", "sumo_bireach.sim.session:SumoSession.step"),
    ("sumo step", "sumo_bireach.sim.session:SumoSession.set_ego_speed"),
    ("world read", "sumo_bireach.sim.session:SumoSession._snapshot"),
    ("ego measure", "sumo_bireach.runner.episode.loop:_Loop.measure"),
    ("contact check", "sumo_bireach.runner.episode.loop:_Loop.end"),
    ("visibility", "sumo_bireach.geometry.visibility:compute_visibility"),
    ("observation", "sumo_bireach.runner.episode.loop:_Loop.sense"),
)
PLANNER_PARTS: tuple[tuple[str, str], ...] = (
    ("planner init", "sumo_bireach.planners.base:Planner.__init__"),
    ("plan, rest", "sumo_bireach.planners.base:Planner.plan"),
    ("desired u_d", "sumo_bireach.planners.shared.desired:desired_for"),
    ("candidate zones", "sumo_bireach.planners.shared.conflicts:candidate_zones"),
    # the particle filters
    ("filter, rest", "sumo_bireach.planners.shared.reachability:BidirectionalReachability.step"),
    ("sample actions", "sumo_bireach.planners.shared.particles:sample_actions"),
    ("closed-form FRS", "sumo_bireach.planners.shared.particles:frs_const_accel"),
    ("closed-form FRS", "sumo_bireach.planners.shared.particles:frs_position_at"),
    ("FRS, zone pairs", "sumo_bireach.planners.shared.reachability:ReachGeometry.states_pairs"),
    ("visible fraction",
     "sumo_bireach.planners.shared.reachability:ReachGeometry.zone_weights"),
    ("observed boxes", "sumo_bireach.planners.shared.reachability:observed_boxes"),
    ("weights", "sumo_bireach.planners.shared.particles:desired_weight"),
    ("weights", "sumo_bireach.planners.shared.particles:combined_weight"),
    ("resample", "sumo_bireach.planners.shared.particles:resample"),
    ("select (DBSCAN)", "sumo_bireach.planners.shared.particles:select_action"),
    ("resample, select", "sumo_bireach.planners.shared.particles:resample_select"),
    # the set checks: leading-edge and the bireach-plus gate
    ("lane visibility", "sumo_bireach.planners.shared.lane_visibility:path_visibility"),
    ("lane visibility", "sumo_bireach.planners.shared.lane_visibility:paths_visible"),
    ("leading edges", "sumo_bireach.planners.shared.lane_visibility:leading_edges_within"),
    ("plan check", "sumo_bireach.planners.shared.gates:plans_clear"),
    ("admissible search", "sumo_bireach.planners.leading_edge:first_admissible"),
    ("gate threats", "sumo_bireach.planners.bireach_plus:BireachPlusPlanner._threats"),
    ("plans", "sumo_bireach.planners.bireach_plus:BireachPlusPlanner._comfort_plans"),
    ("plans", "sumo_bireach.planners.bireach_plus:BireachPlusPlanner._emergency_plan"),
    ("gate check, rest", "sumo_bireach.planners.bireach_plus:BireachPlusPlanner._clear"),
    ("gate verdicts, rest", "sumo_bireach.planners.bireach_plus:BireachPlusPlanner._verdicts"),
    # occluded-particles
    ("closed-form FRS", "sumo_bireach.planners.occluded_particles:_initial_states"),
    ("phantoms", "sumo_bireach.planners.occluded_particles:sample_phantoms"),
    ("phantoms", "sumo_bireach.planners.occluded_particles:phantoms_on"),
    ("count overlaps", "sumo_bireach.planners.occluded_particles:add_overlaps"),
    # the oracle
    ("s-t search", "sumo_bireach.planners.shared.st_search:plan_from"),
)
FLOOR = frozenset(p for p, _ in FLOOR_PARTS) | {EPISODE}


class _Clock:
    """Own (exclusive) CPU time and calls per part: a stack of the time children took."""

    def __init__(self) -> None:
        self.own_ns: dict[str, int] = defaultdict(int)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[int] = []

    def wrap(self, part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        stack, own, calls, now = self._stack, self.own_ns, self.calls, time.process_time_ns

        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            stack.append(0)
            t0 = now()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = now() - t0
                own[part] += dt - stack.pop()
                calls[part] += 1
                if stack:
                    stack[-1] += dt

        timed.__wrapped_part__ = part  # type: ignore[attr-defined]
        return timed

    def reset(self) -> None:
        self.own_ns.clear()
        self.calls.clear()


def _resolve(where: str) -> tuple[Any, str, Any]:
    """(owner, attribute, original) of ``module:name`` or ``module:Class.name``."""
    mod_name, _, path = where.partition(":")
    try:
        owner: Any = importlib.import_module(mod_name)
        *classes, attr = path.split(".")
        for c in classes:
            owner = getattr(owner, c)
        original = owner.__dict__[attr]
    except (ImportError, AttributeError, KeyError):
        raise BireachError(f"bench profile: cannot find {where} to time (renamed?)") from None
    return owner, attr, original


@contextmanager
def installed(clock: _Clock, parts: tuple[tuple[str, str], ...]) -> Iterator[None]:
    """The timing wrappers of ``parts`` in place while the block runs; the originals after."""
    undo: list[tuple[Any, str, Any]] = []
    try:
        for part, where in parts:
            owner, attr, original = _resolve(where)
            if isinstance(owner, type):
                undo.append((owner, attr, original))
                setattr(owner, attr, clock.wrap(part, original))
                continue
            timed = clock.wrap(part, original)
            # the function under every name a module of the package imported it as
            for mod in [m for n, m in sys.modules.items()
                        if n == PACKAGE or n.startswith(PACKAGE + ".")]:
                if getattr(mod, attr, None) is original:
                    undo.append((mod, attr, original))
                    setattr(mod, attr, timed)
        yield
    finally:
        for owner, attr, original in reversed(undo):
            setattr(owner, attr, original)


@dataclass
class PlannerProfile:
    """One planner's episodes: steps, total and own time per part (ns), calls per part."""

    planner: str
    episodes: int = 0
    steps: int = 0
    errors: int = 0
    total_ns: int = 0  # the episodes' CPU time, measured around them
    own_ns: dict[str, int] = field(default_factory=dict)
    calls: dict[str, int] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        steps = max(self.steps, 1)
        parts_ns = sum(self.own_ns.values())
        total_ms = self.total_ns * 1e-6
        parts = []
        for part, ns in self.own_ns.items():
            parts.append({"part": part, "floor": part in FLOOR,
                          "ms_per_step": round(ns * 1e-6 / steps, 5),
                          "calls": self.calls.get(part, 0),
                          "calls_per_step": round(self.calls.get(part, 0) / steps, 3),
                          "share": round(ns / parts_ns, 4) if parts_ns else 0.0})
        floor = sum(ns for p, ns in self.own_ns.items() if p in FLOOR)
        return {"planner": self.planner, "episodes": self.episodes, "steps": self.steps,
                "errors": self.errors,
                "ms_per_step": round(total_ms / steps, 5),
                "parts_ms_per_step": round(parts_ns * 1e-6 / steps, 5),
                "floor_ms_per_step": round(floor * 1e-6 / steps, 5),
                "ms_per_sim": round(total_ms / max(self.episodes, 1), 3),
                "parts": parts}


def profile_networks(names: list[str] | None, tmp: Path, root: Path = Path("networks")
                     ) -> list[NetworkRef]:
    """``bench sweep``'s networks, or the named ones (a folder, or a name under ``root``)."""
    if not names:
        return bench_networks(tmp, root)
    paths = [Path(n) if Path(n).is_dir() else root / n for n in names]
    return find_networks(paths)


def check_profile_planners(names: list[str] | None) -> list[str]:
    """The planners to profile (default: the six built-in ones, oracle included)."""
    if names is not None and not names:
        raise InputError("--planners: no planner given (a comma-separated list of names)")
    planners = list(dict.fromkeys(names)) if names else sorted(KNOWN)
    unknown = [p for p in planners if p not in KNOWN]
    if unknown:
        raise InputError(f"bench profile: unknown planner {unknown[0]!r} (built-in ones: "
                         f"{', '.join(sorted(KNOWN))})")
    return planners


def run_profile(config: Config, planners: list[str] | None = None,
                networks: list[NetworkRef] | None = None, scenarios: int = SCENARIOS,
                root: Path = Path("networks")) -> tuple[list[dict[str, Any]], list[str]]:
    """Profile every planner on every (network, scenario); one record per planner (see
    :meth:`PlannerProfile.record`) and the network names."""
    from ..episode.loop import run_episode

    if scenarios < 1:
        raise InputError(f"--scenarios: must be at least 1, got {scenarios}")
    planners = check_profile_planners(planners)
    if networks is None:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="bench-profile-") as tmp:
            networks = profile_networks(None, Path(tmp), root)
            return _profile(config, planners, networks, scenarios, run_episode)
    return _profile(config, planners, networks, scenarios, run_episode)


def _profile(config: Config, planners: list[str], networks: list[NetworkRef], scenarios: int,
             run_episode: Callable[..., Any]) -> tuple[list[dict[str, Any]], list[str]]:
    maps = [cached_roadmap(n.path, config.world) for n in networks]
    cases = [(rm, generate_scenario(rm, ROOT_SEED, i, config)) for rm in maps
             for i in range(scenarios)]
    inits = []
    for p in planners:  # imported before the wrappers go in, so that they find them
        cls = planner_class(p)
        if "__init__" in cls.__dict__:
            inits.append(("planner init", f"{cls.__module__}:{cls.__qualname__}.__init__"))
    clock = _Clock()
    out = []
    with installed(clock, FLOOR_PARTS + PLANNER_PARTS + tuple(dict.fromkeys(inits))):
        episode = clock.wrap(EPISODE, run_episode)
        episode(*cases[0], "naive", config)  # warm-up: imports, the networks' first use
        warm_up_compiled()  # and every planner's compiled loops, as a sweep's workers
        for p in planners:
            prof = PlannerProfile(p)
            # every planner pays its own per-route work (zones, tables), as in bench sweep's
            # fresh workers; the road maps stay loaded
            caches.clear_all()
            # what the process holds (the emptied caches' cycles collected) is left out of
            # the collector's passes, as a sweep's fresh worker holds little: a full pass
            # over a long-lived process's objects would land on whichever part is running
            gc.collect()
            gc.freeze()
            clock.reset()
            try:
                for rm, sc in cases:
                    t0 = time.process_time_ns()
                    res = episode(rm, sc, p, config)
                    prof.total_ns += time.process_time_ns() - t0
                    prof.episodes += 1
                    prof.steps += int(res.row.get("steps") or 0)
                    prof.errors += res.row.get("outcome") == "error"
            finally:
                gc.unfreeze()
            prof.own_ns = {k: v for k, v in _ordered(clock.own_ns).items()}
            prof.calls = dict(clock.calls)
            out.append(prof.record())
    return out, [n.name for n in networks]


def _ordered(own: dict[str, int]) -> dict[str, int]:
    """Parts in the order of the tables above (floor first), with the episode's rest last."""
    order = list(dict.fromkeys([p for p, _ in FLOOR_PARTS] + [EPISODE]
                               + [p for p, _ in PLANNER_PARTS]))
    return {p: max(own[p], 0) for p in order if p in own}


def format_profile(records: list[dict[str, Any]], networks: list[str], scenarios: int) -> str:
    lines = [f"bench profile: {len(networks)} networks ({', '.join(networks)}) x {scenarios} "
             f"scenarios, root seed {ROOT_SEED}; CPU ms per planning step (SUMO included)"]
    base = next((r for r in records if r["planner"] == "naive"), None)
    for r in records:
        lines += ["", f"{r['planner']}: {r['episodes']} simulations, {r['steps']} steps, "
                      f"{r['ms_per_sim']:.1f} ms per simulation"
                  + (f" ({r['ms_per_sim'] / base['ms_per_sim']:.2f} x naive)"
                     if base and base["ms_per_sim"] else "")
                  + (f", {r['errors']} errors" if r["errors"] else ""),
                  f"  {'part':<22}{'ms/step':>9}{'share':>8}{'calls/step':>12}"]
        for part in r["parts"]:
            mark = "*" if part["floor"] else " "
            lines.append(f" {mark}{part['part']:<22}{part['ms_per_step']:>9.4f}"
                         f"{100 * part['share']:>7.1f}%{part['calls_per_step']:>12.2f}")
        floor_share = r["floor_ms_per_step"] / r["parts_ms_per_step"] \
            if r["parts_ms_per_step"] else 0.0
        lines.append(f"  {'floor (*)':<22}{r['floor_ms_per_step']:>9.4f}"
                     f"{100 * floor_share:>7.1f}%")
        lines.append(f"  {'total':<22}{r['ms_per_step']:>9.4f}{100.0:>7.1f}%")
    lines += ["", "* the floor: parts every planner pays (SUMO, world read, measurement, contact "
                  "check, visibility, observation, the loop)."]
    return "\n".join(lines)


def bench_profile_command(config: Config, *, planners: list[str] | None = None,
                          networks: list[str] | None = None, scenarios: int = SCENARIOS,
                          as_json: bool = False) -> int:
    """``sumo-bireach bench profile [--planners ...] [--networks ...] [--scenarios N]
    [--json]``: :func:`run_profile`'s records, printed as tables or JSON."""
    import tempfile

    planners = check_profile_planners(planners)
    with tempfile.TemporaryDirectory(prefix="bench-profile-") as tmp:
        nets = profile_networks(networks, Path(tmp))
        records, names = run_profile(config, planners, nets, int(scenarios))
    if as_json:
        print(json.dumps(records))
    else:
        print(format_profile(records, names, int(scenarios)))
    return 0
