"""The robot file contract (``puma_description.robot``): the shipped robots load with their
stated numbers, and every bad robot file is refused with a message that names the fault.

The bad files are built in ``tmp_path`` from :func:`arm_urdf`, a 3-joint revolute arm that
needs nothing installed (``test_chain.py`` uses it too): a ``world`` root, a fixed mount
joint between ``base_link`` and the first joint, non-axis-aligned axes, a movable joint off
the chain (which the loader must fix), and a fixed tool joint at the tip.
"""
from __future__ import annotations

import math
import os
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

import puma_description
from puma_description.robot import Robot, RobotFileError, known_robots, load_robot, resolve_uri

ARM_JOINTS = ("j1", "j2", "j3")
# The arm's URDF <limit> (per joint: lower, upper, velocity, effort) and the robot file's
# acceleration and jerk limits (URDF has none).
ARM_URDF_LIMITS = {"j1": (-2.5, 2.5, 2.0, 40.0), "j2": (-1.5, 2.0, 1.5, 30.0), "j3": (-3.0, 1.0, 3.0, 10.0)}
ARM_ACC = {"j1": 4.0, "j2": 5.0, "j3": 6.0}
ARM_JERK = {"j1": 80.0, "j2": 100.0, "j3": 120.0}


# ------------------------------------------------------------------------------- helpers
def _link(name, mass, com, visual=""):
    return f"""  <link name="{name}">
    <inertial>
      <origin xyz="{com}" rpy="0.1 -0.2 0.3"/>
      <mass value="{mass}"/>
      <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.03" iyz="0.0005" izz="0.025"/>
    </inertial>{visual}
  </link>
"""


def _joint(name, jtype, parent, child, xyz, rpy, axis=None, limit=None):
    ax = f'\n    <axis xyz="{axis}"/>' if axis else ""
    lim = ""
    if limit is not None:
        lo, hi, vel, eff = limit
        lim = f'\n    <limit lower="{lo}" upper="{hi}" velocity="{vel}" effort="{eff}"/>'
    return f"""  <joint name="{name}" type="{jtype}">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/>{ax}{lim}
  </joint>
"""


def arm_urdf(mesh: str | None = None, j3_type: str = "revolute") -> str:
    """A 3-joint revolute arm with inertials: ``world -> base_link -> mount -> j1 j2 j3 ->
    tool``; ``aux`` is a revolute joint off the chain (on link2). ``mesh``: a filename that
    link1's visual references (none without it)."""
    visual = ""
    if mesh is not None:
        visual = f"""
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="{mesh}" scale="1 1 1"/></geometry>
    </visual>"""
    L = ARM_URDF_LIMITS
    return (
        '<?xml version="1.0"?>\n<robot name="arm3">\n'
        + '  <link name="world"/>\n'
        + _link("base_link", 2.0, "0 0 0.05")
        + _link("mount", 0.5, "0 0 0.02")
        + _link("link1", 3.0, "0.01 0.02 0.1", visual)
        + _link("link2", 2.0, "0.15 0.0 0.01")
        + _link("link3", 1.0, "0.1 -0.01 0.0")
        + _link("sensor", 0.2, "0 0 0")
        + '  <link name="tool"/>\n'
        + _joint("world_joint", "fixed", "world", "base_link", "0.3 -0.2 0.1", "0.2 0.1 -0.4")
        + _joint("mount_joint", "fixed", "base_link", "mount", "0.02 0.01 0.12", "0 0 0.5")
        + _joint("j1", "revolute", "mount", "link1", "0 0 0.05", "0 0 0", "0 0 1", L["j1"])
        + _joint("j2", "revolute", "link1", "link2", "0.05 0.0 0.2", "1.5707963267948966 0 0.3",
                 "0 0.6 0.8", L["j2"])
        + _joint("j3", j3_type, "link2", "link3", "0.35 0.02 -0.03", "-0.4 0.7 0.1", "1 1 1",
                 L["j3"])
        + _joint("aux", "revolute", "link2", "sensor", "0.1 0 0.05", "0 0 0", "1 0 0",
                 (-1.0, 1.0, 1.0, 1.0))
        + _joint("tool_joint", "fixed", "link3", "tool", "0.2 0.03 0.01", "0.3 -0.5 1.1")
        + "</robot>\n")


def arm_file() -> dict:
    """The arm's robot file as a dict: acceleration and jerk limits added to the URDF's."""
    return {
        "name": "arm3",
        "description": "a 3-joint revolute arm written by test_robot.py",
        "urdf": "arm3.urdf",
        "base_link": "base_link",
        "tip_link": "tool",
        "ik": "numeric",
        "joint_limits": {j: {"has_acceleration_limits": True, "max_acceleration": ARM_ACC[j],
                             "has_jerk_limits": True, "max_jerk": ARM_JERK[j]} for j in ARM_JOINTS},
    }


def write_arm(d: pathlib.Path, robot: dict | None = None, urdf: str | None = None,
              with_mesh: bool = True) -> pathlib.Path:
    """Write ``arm3.urdf`` (``urdf`` or :func:`arm_urdf`, its mesh referenced relative to the
    URDF and created under ``meshes/``) and ``arm3.yaml`` in ``d``; the robot file's path."""
    d = pathlib.Path(d)
    (d / "meshes").mkdir(parents=True, exist_ok=True)
    if with_mesh:
        (d / "meshes" / "link1.stl").write_text(
            "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\n"
            "endloop\nendfacet\nendsolid t\n")
    (d / "arm3.urdf").write_text(urdf if urdf is not None else arm_urdf("meshes/link1.stl"))
    f = d / "arm3.yaml"
    f.write_text(yaml.safe_dump(robot if robot is not None else arm_file(), sort_keys=False))
    return f


def refused(path) -> str:
    """The message of the RobotFileError that loading ``path`` raises (one line)."""
    with pytest.raises(RobotFileError) as e:
        load_robot(path)
    msg = str(e.value)
    assert "\n" not in msg, msg
    return msg


def mesh_files(urdf_text: str):
    return [m.get("filename") for m in ET.fromstring(urdf_text).iter("mesh")]


def joint_types(urdf_text: str) -> dict:
    return {j.get("name"): j.get("type") for j in ET.fromstring(urdf_text).findall("joint")}


@pytest.fixture(scope="module")
def shipped():
    return {name: load_robot(name) for name in ("puma560", "ur5", "panda")}


# ------------------------------------------------------------------------------- shipped robots
def test_shipped_robots_load(shipped):
    assert {"puma560", "ur5", "panda"} <= set(known_robots())
    for name, n in (("puma560", 6), ("ur5", 6), ("panda", 7)):
        r = shipped[name]
        assert isinstance(r, Robot) and r.name == name
        assert r.n == n == len(r.joint_names) == len(r.chain)
        for key in ("q_min", "q_max", "v_max", "a_max", "j_max", "tau_max", "armature", "viscous",
                    "coulomb_pos", "coulomb_neg", "stiffness", "damping"):
            arr = getattr(r, key)
            assert arr.shape == (n,) and np.all(np.isfinite(arr)), key
        assert np.all(r.q_min < r.q_max)
        for key in ("v_max", "a_max", "j_max", "tau_max"):
            assert np.all(getattr(r, key) > 0), (name, key)
        assert name in r.describe() and f"{n} joints" in r.describe()
        assert r.within_limits(0.5 * (r.q_min + r.q_max))
        assert not r.within_limits(r.q_max + 0.01)
    assert load_robot() .name == "puma560" and load_robot(None).name == "puma560"  # the default


def test_default_robot_object_passes_through(shipped):
    assert load_robot(shipped["ur5"]) is shipped["ur5"]


def test_panda_fingers_are_fixed(shipped):
    panda = shipped["panda"]
    assert set(panda.fixed_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    types = joint_types(panda.urdf_text)
    assert types["panda_finger_joint1"] == types["panda_finger_joint2"] == "fixed"
    for j in panda.joint_names:
        assert types[j] == "revolute"
    # the URDF on disk has them prismatic: the robot's text, not the file, is what gets loaded
    on_disk = joint_types(panda.urdf_path.read_text())
    assert on_disk["panda_finger_joint1"] == "prismatic"
    assert shipped["ur5"].fixed_joints == () and shipped["puma560"].fixed_joints == ()


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_mesh_paths_are_absolute_existing_files(shipped, name):
    meshes = mesh_files(shipped[name].urdf_text)
    assert meshes, f"{name}: no meshes in urdf_text"
    for fn in meshes:
        assert os.path.isabs(fn) and pathlib.Path(fn).is_file(), fn
    assert "package://" not in shipped[name].urdf_text.replace("libgazebo", "")


def test_puma_numbers_are_the_table(shipped):
    puma, table = shipped["puma560"], puma_description.load_table()
    assert puma.ik == "puma560"
    assert puma.joint_names == tuple(table.joint_names)
    for key in ("q_min", "q_max", "v_max", "a_max", "j_max", "tau_max", "armature", "viscous",
                "coulomb_pos", "coulomb_neg"):
        np.testing.assert_array_equal(getattr(puma, key), getattr(table, key), err_msg=key)
    np.testing.assert_array_equal(puma.stiffness, 0.0)
    np.testing.assert_array_equal(puma.damping, 0.0)
    # the closed-form IK reads the DH numbers through the robot
    for key in ("a", "d", "alpha", "offset", "tool_xyz"):
        np.testing.assert_array_equal(getattr(puma, key), getattr(table, key), err_msg=key)
    assert puma.table is not None and puma.limit_sources[("joint_1", "max_jerk")] == "table"
    # a robot without a table lends nothing
    with pytest.raises(AttributeError, match="has no 'a'"):
        shipped["ur5"].a


def test_panda_limits_are_frankas(shipped):
    """[FCI] "Robot and interface specifications", as panda.yaml states them."""
    p = shipped["panda"]
    assert p.ik == "numeric" and p.table is None
    np.testing.assert_allclose(p.q_min, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(p.q_max, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_allclose(p.v_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(p.a_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_array_equal(p.j_max, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    np.testing.assert_allclose(p.tau_max, [87] * 4 + [12] * 3)
    assert p.limit_sources[("panda_joint1", "max_jerk")] == "robot file"
    assert p.limit_sources[("panda_joint1", "max_velocity")] == "URDF"
    for key in ("armature", "viscous", "coulomb_pos", "coulomb_neg"):
        np.testing.assert_array_equal(getattr(p, key), 0.0)


def test_pin_model_joints_are_the_chain(shipped, tmp_path):
    robots = list(shipped.values()) + [load_robot(write_arm(tmp_path))]
    for r in robots:
        model = r.pin_model()
        assert tuple(model.names[1:]) == r.joint_names, r.name
        assert model.nq == model.nv == r.n
        assert model.existFrame(r.base_link) and model.existFrame(r.tip_link)
        assert r.pin_model() is not model  # a new model per call


def test_ur5_package_uri_resolves(shipped):
    ur5 = shipped["ur5"]
    uri = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    assert yaml.safe_load(pathlib.Path(ur5.source).read_text())["urdf"] == uri
    p = resolve_uri(uri, pathlib.Path("/nonexistent"))
    assert p.is_file() and p == ur5.urdf_path
    with pytest.raises(FileNotFoundError, match="no-such-package"):
        resolve_uri("package://no-such-package/x.urdf", pathlib.Path("."))


# ------------------------------------------------------------------------------- lookup
def test_load_by_path(tmp_path, shipped):
    f = write_arm(tmp_path)
    for arg in (f, str(f)):
        r = load_robot(arg)
        assert r.name == "arm3" and r.joint_names == ARM_JOINTS and r.source == str(f.resolve())
    # a shipped robot's own file, by path, is the same robot as by name
    by_path = load_robot(shipped["ur5"].source)
    assert by_path.joint_names == shipped["ur5"].joint_names
    np.testing.assert_array_equal(by_path.j_max, shipped["ur5"].j_max)
    # the name defaults to the file's stem
    d = arm_file()
    del d["name"]
    g = write_arm(tmp_path / "stem", d)
    assert load_robot(g).name == "arm3"


def test_unknown_name_lists_known_robots():
    msg = refused("no_such_robot")
    assert "no_such_robot" in msg and "known robots" in msg
    for name in ("panda", "puma560", "ur5"):
        assert name in msg
    assert "no such file" in refused("/nonexistent/dir/robot.yaml")
    assert "not a robot name" in refused("bad name!")


# ------------------------------------------------------------------------------- the test arm
def test_arm_loads(tmp_path):
    f = write_arm(tmp_path)
    r = load_robot(f)
    assert r.joint_names == ARM_JOINTS and r.n == 3 and r.ik == "numeric" and r.table is None
    assert r.fixed_joints == ("aux",)
    assert joint_types(r.urdf_text)["aux"] == "fixed"
    np.testing.assert_array_equal(r.q_min, [ARM_URDF_LIMITS[j][0] for j in ARM_JOINTS])
    np.testing.assert_array_equal(r.q_max, [ARM_URDF_LIMITS[j][1] for j in ARM_JOINTS])
    np.testing.assert_array_equal(r.v_max, [ARM_URDF_LIMITS[j][2] for j in ARM_JOINTS])
    np.testing.assert_array_equal(r.tau_max, [ARM_URDF_LIMITS[j][3] for j in ARM_JOINTS])
    np.testing.assert_array_equal(r.a_max, [ARM_ACC[j] for j in ARM_JOINTS])
    np.testing.assert_array_equal(r.j_max, [ARM_JERK[j] for j in ARM_JOINTS])
    for key in ("armature", "viscous", "coulomb_pos", "coulomb_neg", "stiffness", "damping"):
        np.testing.assert_array_equal(getattr(r, key), 0.0)
    (mesh,) = mesh_files(r.urdf_text)
    assert mesh == str(tmp_path / "meshes" / "link1.stl")
    assert r.limit_sources[("j1", "max_velocity")] == "URDF"
    assert r.limit_sources[("j1", "max_acceleration")] == "robot file"


def test_absolute_and_file_uri_paths(tmp_path):
    stl = tmp_path / "meshes" / "link1.stl"
    write_arm(tmp_path)  # creates the mesh
    for ref in (str(stl), f"file://{stl}"):
        (tmp_path / "abs").mkdir(exist_ok=True)
        d = arm_file()
        d["urdf"] = str(tmp_path / "abs" / "arm3.urdf")
        f = write_arm(tmp_path / "abs", d, urdf=arm_urdf(ref), with_mesh=False)
        assert mesh_files(load_robot(f).urdf_text) == [str(stl)]


def test_joint_limits_override_the_urdf(tmp_path):
    d = arm_file()
    d["joint_limits"]["j2"].update(has_velocity_limits=True, max_velocity=0.75, has_position_limits=True,
                                   min_position=-0.5, max_position=0.5, has_effort_limits=True, max_effort=12.5)
    r = load_robot(write_arm(tmp_path, d))
    np.testing.assert_array_equal(r.v_max, [2.0, 0.75, 3.0])
    np.testing.assert_array_equal(r.q_min, [-2.5, -0.5, -3.0])
    np.testing.assert_array_equal(r.q_max, [2.5, 0.5, 1.0])
    np.testing.assert_array_equal(r.tau_max, [40.0, 12.5, 10.0])
    assert r.limit_sources[("j2", "max_velocity")] == "robot file"
    assert r.limit_sources[("j1", "max_velocity")] == "URDF"


def test_ros2_control_keys_we_do_not_use_are_accepted(tmp_path):
    d = arm_file()
    d["joint_limits"]["j1"].update(has_deceleration_limits=False, max_deceleration=0.0, angle_wraps=False)
    assert load_robot(write_arm(tmp_path, d)).n == 3


def test_actuators(tmp_path):
    d = arm_file()
    d["actuators"] = {"j1": {"armature": 0.5, "viscous": 2.0, "coulomb": [3.0, 2.5]},
                      "j3": {"coulomb": 1.25, "stiffness": 400.0, "damping": 1.5}}
    r = load_robot(write_arm(tmp_path, d))
    np.testing.assert_array_equal(r.armature, [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(r.viscous, [2.0, 0.0, 0.0])
    np.testing.assert_array_equal(r.coulomb_pos, [3.0, 0.0, 1.25])
    np.testing.assert_array_equal(r.coulomb_neg, [2.5, 0.0, 1.25])
    np.testing.assert_array_equal(r.stiffness, [0.0, 0.0, 400.0])
    np.testing.assert_array_equal(r.damping, [0.0, 0.0, 1.5])


# ------------------------------------------------------------------------------- bad files
def _bad(tmp_path, mutate=None, urdf=None, with_mesh=True) -> str:
    d = arm_file()
    if mutate is not None:
        mutate(d)
    return refused(write_arm(tmp_path, d, urdf=urdf, with_mesh=with_mesh))


def test_urdf_that_does_not_parse(tmp_path):
    msg = _bad(tmp_path, urdf=arm_urdf().replace("</robot>", ""))
    assert "arm3.urdf" in msg and "does not parse" in msg
    msg = _bad(tmp_path, urdf='<?xml version="1.0"?><sdf version="1.6"/>')
    assert "<sdf>" in msg and "<robot>" in msg
    msg = _bad(tmp_path, urdf=arm_urdf().replace('xyz="1 1 1"', 'xyz="1 one 1"'))
    assert "j3" in msg and "axis" in msg


def test_missing_urdf_file(tmp_path):
    msg = _bad(tmp_path, lambda d: d.update(urdf="elsewhere/none.urdf"))
    assert "elsewhere/none.urdf" in msg and "no such file" in msg


def test_missing_mesh(tmp_path):
    msg = _bad(tmp_path, with_mesh=False)
    assert "meshes/link1.stl" in msg and "missing" in msg
    msg = _bad(tmp_path, urdf=arm_urdf("package://no-such-package/m.stl"))
    assert "package://no-such-package/m.stl" in msg


def test_tip_link_not_in_the_urdf(tmp_path):
    msg = _bad(tmp_path, lambda d: d.update(tip_link="gripper"))
    assert "tip_link 'gripper' is not a link of the URDF" in msg
    msg = _bad(tmp_path, lambda d: d.update(base_link="plinth"))
    assert "base_link 'plinth' is not a link of the URDF" in msg
    msg = _bad(tmp_path, lambda d: d.update(base_link="link3", tip_link="link1"))
    assert "does not descend from base_link" in msg


def test_chain_without_movable_joint(tmp_path):
    def mutate(d):
        d.update(base_link="link3", tip_link="tool")
        d.pop("joint_limits")
    assert "link3 -> tool has no movable joint" in _bad(tmp_path, mutate)


def test_missing_top_level_keys(tmp_path):
    for key in ("urdf", "base_link", "tip_link"):
        msg = _bad(tmp_path / key, lambda d: d.pop(key))
        assert f"{key} is missing" in msg


@pytest.mark.parametrize("kind,key,flag", [("acceleration", "max_acceleration", "has_acceleration_limits"),
                                           ("jerk", "max_jerk", "has_jerk_limits")])
def test_missing_acceleration_or_jerk_limit(tmp_path, kind, key, flag):
    msg = _bad(tmp_path, lambda d: d["joint_limits"]["j2"].pop(key))
    assert f"joint j2 has no {kind} limit" in msg
    assert f"joint_limits.j2.{flag}: true" in msg and key in msg
    assert "URDF has no acceleration or jerk limits" in msg


def test_joint_without_any_limits_entry(tmp_path):
    msg = _bad(tmp_path, lambda d: d["joint_limits"].pop("j3"))
    assert "joint j3 has no acceleration limit" in msg and "max_acceleration" in msg


def test_missing_velocity_in_urdf_and_file(tmp_path):
    msg = _bad(tmp_path, urdf=arm_urdf("meshes/link1.stl").replace('velocity="1.5" ', ""))
    assert "joint j2 has no velocity limit" in msg and "max_velocity" in msg


@pytest.mark.parametrize("value,words", [(-3.0, "must be positive"), (0.0, "must be positive"),
                                         (float("nan"), "must be finite"), (float("inf"), "must be finite"),
                                         ("fast", "must be a number"), (True, "must be a number"),
                                         (None, "must be a number")])
def test_bad_limit_value(tmp_path, value, words):
    msg = _bad(tmp_path, lambda d: d["joint_limits"]["j1"].update(max_acceleration=value))
    assert "joint_limits.j1.max_acceleration" in msg and words in msg


def test_word_in_urdf_limit(tmp_path):
    msg = _bad(tmp_path, urdf=arm_urdf("meshes/link1.stl").replace('velocity="2.0"', 'velocity="fast"'))
    assert "joint j1 max_velocity" in msg and "must be a number" in msg and "'fast'" in msg
    # the robot file's value wins over the URDF's (so the word is never read)
    d = arm_file()
    d["joint_limits"]["j1"]["max_velocity"] = 1.0
    f = write_arm(tmp_path, d, urdf=arm_urdf("meshes/link1.stl").replace('velocity="2.0"', 'velocity="fast"'))
    assert load_robot(f).v_max[0] == 1.0


def test_continuous_joint_is_revolute_in_the_robots_urdf(tmp_path):
    urdf = arm_urdf("meshes/link1.stl", j3_type="continuous")
    msg = _bad(tmp_path, urdf=urdf)  # a continuous joint has no range: the file must give one
    assert "joint j3 has no position limit" in msg and "min_position, max_position" in msg
    d = arm_file()
    d["joint_limits"]["j3"].update(has_position_limits=True, min_position=-4.0, max_position=4.0)
    r = load_robot(write_arm(tmp_path, d, urdf=urdf))
    assert r.chain[2].type == "continuous"
    assert r.q_min[2] == -4.0 and r.q_max[2] == 4.0 and r.v_max[2] == 3.0
    j3 = [j for j in ET.fromstring(r.urdf_text).findall("joint") if j.get("name") == "j3"][0]
    assert j3.get("type") == "revolute"
    lim = j3.find("limit")
    assert [float(lim.get(k)) for k in ("lower", "upper", "velocity", "effort")] == [-4.0, 4.0, 3.0, 10.0]
    model = r.pin_model()  # (cos, sin) for a continuous joint would make nq = n + 1
    assert model.nq == model.nv == r.n
    q = np.array([0.3, -0.4, 3.5])
    T, J = r.kinematics.fk_jacobian_one(q)
    np.testing.assert_allclose(T, r.kinematics.fkine(q), atol=1e-12)
    np.testing.assert_allclose(J, r.kinematics.jacobian(q), atol=1e-12)


def test_negative_urdf_velocity(tmp_path):
    msg = _bad(tmp_path, urdf=arm_urdf("meshes/link1.stl").replace('velocity="3.0"', 'velocity="-3.0"'))
    assert "joint j3 max_velocity" in msg and "must be positive" in msg


def test_position_range_upside_down(tmp_path):
    msg = _bad(tmp_path, lambda d: d["joint_limits"]["j1"].update(min_position=1.0, max_position=-1.0))
    assert "joint j1: min_position 1.0 is not below max_position -1.0" in msg


def test_joint_limits_name_not_in_chain(tmp_path):
    msg = _bad(tmp_path, lambda d: d["joint_limits"].update(aux={"max_velocity": 1.0}))
    assert "joint_limits names 'aux', which is not a joint of the chain" in msg and "j1, j2, j3" in msg


def test_unknown_top_level_key(tmp_path):
    msg = _bad(tmp_path, lambda d: d.update(joint_limit={}))
    assert "unknown key 'joint_limit'" in msg and "joint_limits" in msg


def test_unknown_joint_limits_key(tmp_path):
    msg = _bad(tmp_path, lambda d: d["joint_limits"]["j2"].update(max_snap=1.0))
    assert "joint_limits.j2.max_snap is not a joint_limits key" in msg and "max_jerk" in msg


def test_bad_ik(tmp_path):
    msg = _bad(tmp_path, lambda d: d.update(ik="bogus"))
    assert "ik 'bogus' is not one of numeric, puma560" in msg
    msg = _bad(tmp_path, lambda d: d.update(ik="puma560"))
    assert "ik puma560" in msg and "needs the PUMA table" in msg


@pytest.mark.parametrize("flag,kind", [("has_velocity_limits", "velocity"), ("has_jerk_limits", "jerk"),
                                       ("has_position_limits", "position")])
def test_limit_flag_false(tmp_path, flag, kind):
    msg = _bad(tmp_path, lambda d: d["joint_limits"]["j1"].update({flag: False}))
    assert f"joint j1: {flag} is false" in msg and f"every {kind} limit" in msg
    msg = _bad(tmp_path, lambda d: d["joint_limits"]["j1"].update({flag: "yes"}))
    assert f"joint_limits.j1.{flag} must be true or false" in msg


def test_unknown_actuator_key(tmp_path):
    msg = _bad(tmp_path, lambda d: d.update(actuators={"j1": {"backlash": 0.01}}))
    assert "actuators.j1.backlash is not an actuator key" in msg and "coulomb" in msg


@pytest.mark.parametrize("actuators,words", [
    ({"j1": {"viscous": -1.0}}, "actuators.j1.viscous must be >= 0"),
    ({"j1": {"armature": "heavy"}}, "actuators.j1.armature must be a number"),
    ({"j1": {"coulomb": [1.0, 2.0, 3.0]}}, "actuators.j1.coulomb must be one value or [positive, negative]"),
    ({"j1": {"coulomb": math.nan}}, "actuators.j1.coulomb must be finite"),
    ({"aux": {"viscous": 1.0}}, "actuators names 'aux', which is not a joint of the chain"),
])
def test_bad_actuators(tmp_path, actuators, words):
    assert words in _bad(tmp_path, lambda d: d.update(actuators=actuators))


def test_not_yaml_or_not_a_mapping(tmp_path):
    f = write_arm(tmp_path)
    f.write_text("name: [unclosed\n")
    assert "not YAML" in refused(f)
    f.write_text("- just\n- a list\n")
    assert "a robot file is a mapping of keys" in refused(f)


def test_bad_demo(tmp_path):
    assert "demo is a mapping of" in _bad(tmp_path, lambda d: d.update(demo={"goal": [0, 0, 0]}))
