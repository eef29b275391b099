"""Limits that are checked (issue "Hardening, round two"): each regression a test.

The config is validated as a whole once every ``--set`` is in. Bad input is one line on stderr
and exit 2, before anything runs or is written.
"""

from __future__ import annotations

import re

import pytest
from test_hardening import _cli, _one_line_exit_2

from sumo_bireach.config import Config, load_config
from sumo_bireach.errors import ConfigError

# (argv with {tmp} for the test's folder, files to write there first, exit status, the pattern
# of the one line on stderr (of stdout with 0))
CASES = {
    "set count_min then count_max": (
        ("config", "--set", "traffic.count_min=10", "--set", "traffic.count_max=10"), {}, 0,
        r"count_min = 10\ncount_max = 10\n"),
    "set count_max then count_min": (
        ("config", "--set", "traffic.count_max=10", "--set", "traffic.count_min=10"), {}, 0,
        r"count_min = 10\ncount_max = 10\n"),
    "file count_min, set count_max": (
        ("config", "--config", "{tmp}/c.toml", "--set", "traffic.count_max=10"),
        {"c.toml": "[traffic]\ncount_min = 10\n"}, 0, r"count_min = 10\ncount_max = 10\n"),
    "count_min above count_max": (
        ("config", "--set", "traffic.count_max=9", "--set", "traffic.count_min=10"), {}, 2,
        r"config traffic\.count_min: must not exceed traffic\.count_max"),
}


@pytest.mark.unit
@pytest.mark.parametrize("argv, files, rc, pattern", CASES.values(), ids=CASES.keys())
def test_limits_are_checked(tmp_path, argv, files, rc, pattern):
    for name, content in files.items():
        (tmp_path / name).write_text(content)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    p = _cli(*(a.replace("{tmp}", str(tmp_path)) for a in argv))
    if rc == 0:
        assert p.returncode == 0, p.stderr
        assert re.search(pattern, p.stdout), p.stdout
        return
    _one_line_exit_2(p, pattern)
    assert "network" not in p.stdout  # no result row: nothing ran
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing left behind


# --- the config as a whole --------------------------------------------------------------------


@pytest.mark.unit
def test_layers_are_validated_once_all_are_in(tmp_path):
    both = Config().merged({"traffic": {"count_min": 10}}, {"traffic": {"count_max": 10}})
    assert (both.traffic.count_min, both.traffic.count_max) == (10, 10)
    # a later layer wins, even over a value that alone would be refused
    assert Config().merged({"sensor": {"range_m": -1}}, {"sensor": {"range_m": 30}}) \
        .sensor.range_m == 30.0
    f = tmp_path / "c.toml"
    f.write_text("[traffic]\ncount_min = 10\n")  # above the default count_max alone
    assert load_config(f, ["traffic.count_max=12"]).traffic.count_min == 10
    with pytest.raises(ConfigError, match=r"traffic\.count_min: must not exceed"):
        load_config(f)
    with pytest.raises(ConfigError, match=r"traffic\.count_min: must not exceed"):
        Config().merged({"traffic": {"count_min": 10}}, {"traffic": {"count_max": 9}})
