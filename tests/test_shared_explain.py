"""LazyExplain: a lazy entry is computed once, when read, and the mapping reads like a dict."""

from __future__ import annotations

import pytest

from sumo_bireach.planners.shared.explain import LazyExplain

pytestmark = pytest.mark.unit


def test_lazy_entries_are_computed_once_on_first_read():
    calls = []

    def costly():
        calls.append(1)
        return [1, 2, 3]

    ex = LazyExplain({"u_d": 0.5, "risk": 0.0}, {"xy": costly}, order=("u_d", "xy"))
    assert list(ex) == ["u_d", "xy", "risk"] and len(ex) == 3
    assert "xy" in ex and "nope" not in ex and not calls  # membership computes nothing
    assert ex["xy"] == [1, 2, 3] and ex["xy"] is ex["xy"]
    assert len(calls) == 1
    assert dict(ex) == {"u_d": 0.5, "xy": [1, 2, 3], "risk": 0.0}
    with pytest.raises(KeyError):
        ex["nope"]
    assert ex.get("nope", 7) == 7
