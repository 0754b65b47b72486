"""The Section 5 study on a tiny sweep: every kind runs through the in-process closed loop,
what was relaxed is recorded with the refusal behind it, and the outputs are written."""
import csv
import json

import numpy as np
import pytest

from minjerk_bringup import study as S

KINDS = ("min_energy", "cartesian_constant_velocity", "cartesian_min_energy", "toppra")


@pytest.fixture(scope="module")
def doc():
    # the minimum of each kind and 1.8 s; a coarse Section 5 grid keeps IPOPT short
    return S.run_study(KINDS, durations=(1.8,), hold=0.1, start_delay=0.2, n_intervals=16)


def test_every_kind_runs_from_its_minimum_to_1_8_s(doc):
    rows = doc["rows"]
    m = doc["minima"]
    # TOPP-RA (v/a only) is the fastest; the Section 5 minimum (jerk and torque too) lies
    # between it and the joint-space optimum's T_min (the planner's own number)
    assert m["toppra"] < m["cartesian_min_energy"]
    assert m["min_energy"] == pytest.approx(rows[0]["t_min"])
    for kind in KINDS:
        Ts = sorted(r["duration"] for r in rows if r["kind"] == kind)
        assert Ts[0] == pytest.approx(m[kind], rel=1e-9) and Ts[-1] == pytest.approx(1.8)
    common = doc["common_duration"]
    assert common == pytest.approx(max(m[k] for k in KINDS if k in S.SMOOTH_KINDS), abs=1e-3)
    assert {r["kind"] for r in rows if abs(r["duration"] - common) < 1e-9} == set(KINDS)


def test_statistics_and_relaxations(doc):
    by = {(r["kind"], round(r["duration"], 6)): r for r in doc["rows"]}
    for r in doc["rows"]:
        if r["outcome"] == "rejected":  # a refusal is a row with its reasons
            assert r["refusals"] and all(x["reason"] for x in r["refusals"])
            continue
        if "max_abs_error" not in r:  # it ran and aborted: the controller's reason
            assert r["error_string"]
            continue
        assert r["outcome"] == "succeeded"
        assert 0 < r["rms_error"] <= r["max_abs_error"] < 0.05
        assert 0 < r["peak_torque_ratio"] <= 1.0
        assert r["jerk_energy"] > 0 and r["peak_jerk"] > 0
        # a relaxation is recorded with the refusal that made it necessary
        assert bool(r["relaxed"]) == bool(r["refusals"])
    cv = by[("cartesian_constant_velocity", 1.8)]
    assert set(cv["relaxed"]) >= {"velocity", "acceleration", "jerk"}
    top = by[("toppra", 1.8)]
    assert "jerk" in top["relaxed"] and "jerk" in top["refusals"][0]["reason"]
    # at the same T the optimal kinds' tracked jerk is orders of magnitude below the
    # non-smooth ones' (what the paper's argument is about)
    for smooth in ("min_energy", "cartesian_min_energy"):
        s = by[(smooth, 1.8)]
        assert s["relaxed"] == []
        assert s["peak_jerk"] * 10 < top["peak_jerk"] and s["peak_jerk"] * 100 < cv["peak_jerk"]
        assert s["max_abs_error"] < cv["max_abs_error"]


def test_outputs(doc, tmp_path):
    made = S.write(tmp_path, doc)
    assert set(made) == {"study_error_vs_duration.png", "study_torque_jerk.png"}
    for f in made:
        assert (tmp_path / f).stat().st_size > 5000
    back = json.loads((tmp_path / "study.json").read_text())
    assert len(back["rows"]) == len(doc["rows"])
    rows = list(csv.DictReader(open(tmp_path / "study.csv")))
    assert len(rows) == len(doc["rows"]) and set(S.CSV_COLUMNS) == set(rows[0])
    ok = [r for r in rows if r["max_abs_error"]]
    assert all(np.isfinite(float(r["max_abs_error"])) for r in ok)


def test_bad_kind_is_refused():
    with pytest.raises(ValueError, match="unknown study kind"):
        S.run_study(("min_energy", "quickest"))
