"""The layout's rules, read from the code's own imports (docs/architecture.md states them):
no import circle, layers call downward only, and no planner imports another planner."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import sumo_bireach

PKG = Path(sumo_bireach.__file__).parent
PLANNERS = ("bireach", "bireach_plus", "leading_edge", "naive", "occluded_particles", "oracle")


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """Every package module -> the package modules it imports (anywhere in the file)."""
    modules = {_module_name(p): p for p in PKG.rglob("*.py")}
    out: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".")
                    base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                cands = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                cands = [a.name for a in node.names]
            else:
                continue
            found |= {c for c in cands if c in modules and c != name}
        out[name] = found
    return out


IMPORTS = _imports()


def _layer(mod: str) -> float:
    """Higher calls lower, never the other way round."""
    order = [
        ("sumo_bireach.cli", 9),
        ("sumo_bireach.runner.bench", 8.5),
        ("sumo_bireach.env", 8),
        ("sumo_bireach.api", 8),
        ("sumo_bireach.runner.experiments", 7.6),
        ("sumo_bireach.runner.sweep", 7.4),
        ("sumo_bireach.runner.analysis", 7.2),
        ("sumo_bireach.runner.episode", 7),
        ("sumo_bireach.runner", 7.8),
        ("sumo_bireach.viz", 6),
        ("sumo_bireach.netbuild", 5),
        ("sumo_bireach.sim", 5),
        ("sumo_bireach.interop", 5),
        ("sumo_bireach.planners.registry", 4),
        ("sumo_bireach.planners.shared", 3),
        ("sumo_bireach.planners.base", 2),
        ("sumo_bireach.planners", 4),
        ("sumo_bireach.scenario", 2),
        ("sumo_bireach.network", 1),
        ("sumo_bireach.geometry", 1),
    ]
    for prefix, rank in order:
        if mod == prefix or mod.startswith(prefix + "."):
            return rank
    return 0  # config, errors, caches, _arrays, outputs, records, sumo_tools: the floor


@pytest.mark.unit
def test_no_import_circle():
    seen: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(m: str, stack: list[str]) -> None:
        seen[m] = 1
        for n in sorted(IMPORTS[m]):
            if seen.get(n) == 1:
                cycle = stack[stack.index(n):] + [n] if n in stack else [m, n]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if n not in seen:
                visit(n, stack + [n])
        seen[m] = 2

    for m in sorted(IMPORTS):
        if m not in seen:
            visit(m, [m])


@pytest.mark.unit
def test_layers_call_downward_only():
    up = [(m, n) for m, ns in IMPORTS.items() for n in ns
          if m != "sumo_bireach" and _layer(n) > _layer(m)]
    assert not up, up


@pytest.mark.unit
def test_no_planner_imports_another_planner():
    """A baseline edited must never change another planner: planners share only planners.shared
    (and the contract in planners.base); the shared machinery imports no planner."""
    planner_mods = {f"sumo_bireach.planners.{p}" for p in PLANNERS}
    assert planner_mods <= set(IMPORTS)
    for m in planner_mods:
        assert not IMPORTS[m] & planner_mods, (m, IMPORTS[m] & planner_mods)
    for m, ns in IMPORTS.items():
        if m.startswith("sumo_bireach.planners.shared"):
            assert not ns & planner_mods, (m, ns & planner_mods)
            assert "sumo_bireach.planners.registry" not in ns, m


@pytest.mark.unit
def test_the_environment_and_run_episode_share_the_stepper():
    """One code path: the environment drives runner.episode.loop's EpisodeStepper (which
    run_episode drives), and no planner or runner job below the benchmarks imports env."""
    assert "sumo_bireach.runner.episode.loop" in IMPORTS["sumo_bireach.env.environment"]
    users = {m for m, ns in IMPORTS.items() if any(n.startswith("sumo_bireach.env") for n in ns)
             and not m.startswith("sumo_bireach.env")}
    assert users <= {"sumo_bireach.runner.bench.env"}, users


@pytest.mark.unit
def test_the_rules_catch_a_violation():
    """The checks above can fail: an upward import and a planner-to-planner import are seen."""
    fake = {"sumo_bireach.planners.naive": {"sumo_bireach.planners.oracle"}}
    planner_mods = {f"sumo_bireach.planners.{p}" for p in PLANNERS}
    assert fake["sumo_bireach.planners.naive"] & planner_mods
    assert _layer("sumo_bireach.runner.episode.loop") > _layer("sumo_bireach.viz.frames")
    assert _layer("sumo_bireach.runner.sweep.sweep") > _layer("sumo_bireach.runner.analysis.report")
    assert _layer("sumo_bireach.planners.shared.gates") > _layer("sumo_bireach.planners.base")
    assert _layer("sumo_bireach.planners.naive") > _layer("sumo_bireach.planners.shared.gates")
    # the environment and the script API call the runner; bench env times the environment
    assert _layer("sumo_bireach.env.environment") > _layer("sumo_bireach.runner.sweep.sweep")
    assert _layer("sumo_bireach.api") > _layer("sumo_bireach.runner.sweep.sweep")
    assert _layer("sumo_bireach.runner.bench.env") > _layer("sumo_bireach.env")
    assert _layer("sumo_bireach.cli") > _layer("sumo_bireach.runner.bench.env")
    # and the import reader sees relative imports in packages and plain modules alike
    assert "sumo_bireach.planners.shared.gates" in IMPORTS["sumo_bireach.planners.leading_edge"]
    assert "sumo_bireach.planners.base" in IMPORTS["sumo_bireach.planners.shared.desired"]


@pytest.mark.unit
def test_interop_reads_the_model_and_alone_imports_commonroad():
    """An export reads the network, the scenario and the config, never the simulation or the
    runner; commonroad-io (an optional extra) is imported in interop/ only."""
    for m, ns in IMPORTS.items():
        if m.startswith("sumo_bireach.interop"):
            assert not [n for n in ns if n.startswith(("sumo_bireach.sim",
                                                       "sumo_bireach.runner"))], m
    outside = []
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            if any(n.split(".")[0] == "commonroad" for n in names):
                if not _module_name(path).startswith("sumo_bireach.interop"):
                    outside.append(_module_name(path))
    assert not outside, outside
