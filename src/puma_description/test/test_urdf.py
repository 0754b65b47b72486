"""The committed URDF is what the table gives, and it says what the table says."""
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from puma_description import generate_urdf, load_table
from puma_description.generate_urdf import URDF_FILE, triangle_inequality_ok, urdf_from_table

TABLE = load_table()


@pytest.fixture(scope="module")
def root():
    return ET.fromstring(URDF_FILE.read_text())


def test_committed_urdf_matches_generator():
    assert URDF_FILE.read_text() == urdf_from_table(TABLE), (
        "urdf/puma560.urdf is out of date: run `python -m puma_description.generate_urdf`")


def test_generator_is_deterministic():
    assert urdf_from_table(TABLE) == urdf_from_table(load_table())


def test_check_mode_exit_codes(tmp_path):
    good = tmp_path / "good.urdf"
    good.write_text(urdf_from_table(TABLE))
    bad = tmp_path / "bad.urdf"
    bad.write_text(urdf_from_table(TABLE).replace("17.4", "17.5"))
    assert generate_urdf.main(["--check", "--output", str(good)]) == 0
    assert generate_urdf.main(["--check", "--output", str(bad)]) == 1
    assert generate_urdf.main(["--check", "--output", str(tmp_path / "missing.urdf")]) == 1
    # the module runs as a script too, with the same exit code
    r = subprocess.run([sys.executable, "-m", "puma_description.generate_urdf", "--check", "--output", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "out of date" in r.stderr


def test_main_writes_the_file(tmp_path):
    out = tmp_path / "sub" / "puma.urdf"
    assert generate_urdf.main(["--output", str(out)]) == 0
    assert out.read_text() == urdf_from_table(TABLE)


def test_links_joints_and_names(root):
    links = [e.get("name") for e in root.findall("link")]
    assert links == ["base_link"] + [f"link_{i}" for i in range(1, 7)] + ["flange", "tool0"]
    revolute = [j for j in root.findall("joint") if j.get("type") == "revolute"]
    assert tuple(j.get("name") for j in revolute) == TABLE.joint_names
    fixed = [j for j in root.findall("joint") if j.get("type") == "fixed"]
    assert [(j.find("parent").get("link"), j.find("child").get("link")) for j in fixed] == [
        ("link_6", "flange"), ("flange", "tool0")]


def test_every_link_has_inertial_and_geometry(root):
    for link in root.findall("link"):
        assert link.find("inertial") is not None, link.get("name")
        assert link.find("inertial/mass") is not None and link.find("inertial/inertia") is not None
    for i in range(1, 7):
        link = root.find(f"link[@name='link_{i}']")
        assert link.findall("visual") and link.findall("collision")
        assert float(link.find("inertial/mass").get("value")) == TABLE.mass[i - 1]


def test_joint_limits_and_dynamics_from_table(root):
    for i, name in enumerate(TABLE.joint_names):
        j = root.find(f"joint[@name='{name}']")
        lim = j.find("limit")
        assert float(lim.get("lower")) == TABLE.q_min[i]
        assert float(lim.get("upper")) == TABLE.q_max[i]
        assert float(lim.get("velocity")) == TABLE.v_max[i]
        assert float(lim.get("effort")) == TABLE.tau_max[i]
        dyn = j.find("dynamics")
        assert float(dyn.get("damping")) == 0.0 and float(dyn.get("friction")) == 0.0
        assert j.find("axis").get("xyz") == "0 0 1"


def test_pinocchio_reads_the_table():
    model = pin.buildModelFromUrdf(str(URDF_FILE))
    assert model.nq == model.nv == 6
    assert tuple(model.names[1:]) == TABLE.joint_names
    np.testing.assert_array_equal(model.lowerPositionLimit, TABLE.q_min)
    np.testing.assert_array_equal(model.upperPositionLimit, TABLE.q_max)
    np.testing.assert_array_equal(model.velocityLimit, TABLE.v_max)
    np.testing.assert_array_equal(model.effortLimit, TABLE.tau_max)
    for f in ("base_link", "flange", "tool0"):
        assert model.existFrame(f)
    # total mass: the links' (frames weigh nothing)
    data = model.createData()
    pin.computeTotalMass(model, data)
    assert data.mass[0] == pytest.approx(TABLE.mass.sum(), abs=1e-12)


@pytest.mark.parametrize("i", range(6))
def test_triangle_inequality_every_link(i):
    I = TABLE.inertia[i]
    assert np.all(I > 0), f"link {i + 1}: principal moments must be positive"
    for k in range(3):
        assert I[k] <= I[(k + 1) % 3] + I[(k + 2) % 3], f"link {i + 1}: {I}"
    assert triangle_inequality_ok(I)


def test_triangle_inequality_of_urdf_inertias(root):
    for link in root.findall("link"):
        e = link.find("inertial/inertia")
        M = np.array([[float(e.get("ixx")), float(e.get("ixy")), float(e.get("ixz"))],
                      [float(e.get("ixy")), float(e.get("iyy")), float(e.get("iyz"))],
                      [float(e.get("ixz")), float(e.get("iyz")), float(e.get("izz"))]])
        ev = np.linalg.eigvalsh(M)
        assert np.all(ev >= 0) and np.all(ev.sum() - ev >= ev - 1e-15), link.get("name")


def test_generator_refuses_invalid_inertia():
    import dataclasses

    bad = dataclasses.replace(TABLE, inertia=np.array([[0.0, 0.35, 0.0]] + TABLE.inertia[1:].tolist()))
    with pytest.raises(ValueError, match="triangle inequality"):
        urdf_from_table(bad)


def test_offsets_go_into_the_joint_origins():
    """A nonzero DH offset: URDF q = 0 is DH q = offset (checked against the DH product)."""
    import dataclasses

    offset = np.array([0.1, -0.3, 0.2, 0.5, -0.4, 0.7])
    t = dataclasses.replace(TABLE, offset=offset)
    model = pin.buildModelFromXML(urdf_from_table(t))
    data = model.createData()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-2, 2, 6)
        T = np.eye(4)
        for i in range(6):
            c, s = np.cos(q[i] + offset[i]), np.sin(q[i] + offset[i])
            ca, sa = np.cos(t.alpha[i]), np.sin(t.alpha[i])
            T = T @ np.array([[c, -s * ca, s * sa, t.a[i] * c], [s, c * ca, -c * sa, t.a[i] * s],
                              [0, sa, ca, t.d[i]], [0, 0, 0, 1]])
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(data.oMf[model.getFrameId("flange")].homogeneous, T, atol=1e-12)
