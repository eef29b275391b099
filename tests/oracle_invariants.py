"""The exact oracle's invariants over a sweep's feasibility verdicts and runs, shared by the
test that sweeps every committed network and the test of the committed results."""

from __future__ import annotations

from collections.abc import Mapping, Sequence


def check_oracle_invariants(feas: Sequence[Mapping[str, str]],
                            runs: Sequence[Mapping[str, str]]) -> dict[tuple[str, str], str]:
    """Assert: one verdict per scenario, none failed, an infeasible one names its blockers;
    every run carries its scenario's verdict; every run that reached the goal was in a feasible
    scenario; the oracle reaches the goal in every feasible one. Returns the verdicts by
    (network, scenario index)."""
    keys = [(f["network"], f["scenario_index"]) for f in feas]
    assert len(keys) == len(set(keys))
    assert all(f["feasible"] in ("true", "false") and not f["error"] for f in feas)
    assert all(f["blockers"] for f in feas if f["feasible"] == "false")
    verdict = dict(zip(keys, (f["feasible"] for f in feas), strict=True))
    for r in runs:
        assert r["feasible"] == verdict[(r["network"], r["scenario_index"])]
        if r["outcome"] == "goal":
            assert r["feasible"] == "true", r
        if r["planner"] == "oracle" and r["feasible"] == "true":
            assert r["outcome"] == "goal", r
    return verdict
