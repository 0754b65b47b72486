"""The PUMA table loader: jerk limits (issue 11) are loaded, checked and refused when missing or bad."""
import pathlib

import numpy as np
import pytest
import yaml

from puma_description import load_table
from puma_description.table import default_config_dir, TABLE_FILE

RAW = yaml.safe_load((default_config_dir() / TABLE_FILE).read_text())


def write(tmp_path, raw) -> pathlib.Path:
    p = tmp_path / "puma.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


def test_jerk_limits_loaded():
    table = load_table()
    np.testing.assert_array_equal(table.j_max, RAW["limits"]["jerk"])
    assert table.j_max.shape == (table.n,) and np.all(table.j_max > 0)


def test_jerk_limits_leave_the_paper_profiles_inside():
    # The yaml's stated reason: j_max = a_max / 0.05 s; the bang-bang at its
    # acceleration-bound T_min peaks at 4 a_max / T_min, well below it for T_min ~ 1 s.
    table = load_table()
    np.testing.assert_allclose(table.j_max, table.a_max / 0.05)


def test_missing_jerk_limits_refused(tmp_path):
    raw = yaml.safe_load(yaml.safe_dump(RAW))
    del raw["limits"]["jerk"]
    with pytest.raises(ValueError, match="limits.jerk is missing"):
        load_table(write(tmp_path, raw))


@pytest.mark.parametrize("bad, what", [([200.0] * 5, "j_max must have 6 values"),
                                       ([200.0, 0.0, 240.0, 160.0, 160.0, 160.0], "must be positive")])
def test_bad_jerk_limits_refused(tmp_path, bad, what):
    raw = yaml.safe_load(yaml.safe_dump(RAW))
    raw["limits"]["jerk"] = bad
    with pytest.raises(ValueError, match=what):
        load_table(write(tmp_path, raw))
