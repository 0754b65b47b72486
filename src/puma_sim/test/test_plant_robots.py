"""The plant on robots other than the PUMA: the shipped ur5 and panda, and a robot file the
suite does not ship (written here). Everything the plant knows comes from the Robot."""
import math
import textwrap

import numpy as np
import pinocchio as pin
import pytest

from puma_description.friction import friction_torque
from puma_description.robot import load_robot
from puma_sim.plant import Plant, default_positions, load_sim_config, plant_urdf
from test_plant import config  # the profile-with-overrides helper (this directory is on sys.path)

DT = 1e-3




@pytest.fixture
def make_plant():
    plants = []

    def make(robot, cfg, **kw):
        p = Plant(robot, cfg, dt=DT, **kw)
        plants.append(p)
        return p

    yield make
    for p in plants:
        p.close()


def gravity_model(robot):
    """Pinocchio's model of the robot (``robot.pin_model()``) with its armature."""
    model = robot.pin_model()
    model.armature = np.asarray(robot.armature, float).copy()
    return model, model.createData()


def inside(robot, frac):
    """A configuration ``frac`` of the way from q_min to q_max on every joint."""
    return robot.q_min + frac * (robot.q_max - robot.q_min)


# ---------------------------------------------------------------- shipped robots


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_plant_takes_names_limits_and_actuators_from_the_robot(make_plant, name):
    robot = load_robot(name)
    p = make_plant(robot, config("realistic"))
    assert p.robot is robot and p.joint_names == robot.joint_names and p.n == robot.n
    np.testing.assert_array_equal(p.q_min, robot.q_min)
    np.testing.assert_array_equal(p.q_max, robot.q_max)
    np.testing.assert_array_equal(p.tau_max, robot.tau_max)
    np.testing.assert_array_equal(p.model.armature, np.zeros(robot.n))   # the armature-free PyBullet copy
    np.testing.assert_array_equal(p._model_ia.armature, robot.armature)
    # no gear ratios in these robot files: the profile's default ratio sets the resolution
    enc = p.config["encoder"]
    np.testing.assert_allclose(p.encoder_resolution,
                               2 * np.pi / (enc["lines"] * enc["quadrature"] * enc["default_gear_ratio"]))
    # it starts at the robot's default, inside every limit, at rest
    s = p.state
    np.testing.assert_allclose(s.q, default_positions(robot), atol=np.max(p.encoder_resolution))
    assert robot.within_limits(s.q) and not s.limit_hit.any() and not s.qd.any()
    # a command of the wrong length names the robot's joints
    with pytest.raises(ValueError, match=f"{robot.n} values.*{robot.joint_names[0]}"):
        p.step(np.zeros(robot.n - 1))


@pytest.mark.parametrize("name", ["ur5", "panda"])
@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_gravity_compensation_holds_the_arm(make_plant, name, profile):
    """tau = g(q) (Pinocchio on robot.pin_model() with the robot's armature) holds the arm still."""
    robot = load_robot(name)
    model, data = gravity_model(robot)
    p = make_plant(robot, config(profile))
    worst = 0.0
    for q0 in (default_positions(robot), inside(robot, 0.3), inside(robot, 0.65)):
        g0 = pin.computeGeneralizedGravity(model, data, q0).copy()
        assert np.any(np.abs(g0) > 1.0), "a pose where gravity loads the arm"
        p.reset(q0, tau=g0)   # the actuators already deliver the holding torque
        for _ in range(1000):
            s = p.step(pin.computeGeneralizedGravity(model, data, p.true_state.q))
        worst = max(worst, np.abs(p.true_state.q - q0).max(), np.abs(s.q - q0).max() - np.max(p.encoder_resolution))
        assert not s.limit_hit.any()
    print(f"{name} {profile}: 1 s of gravity compensation, max drift {worst:.3g} rad")
    assert worst < 1e-6
    # and without it, gravity pulls the arm away
    p.reset(inside(robot, 0.3))
    for _ in range(200):
        s = p.step(np.zeros(robot.n))
    assert np.abs(p.true_state.q - inside(robot, 0.3)).max() > 1e-3


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_one_step_is_pinocchio_aba_and_saturation_is_the_robots(make_plant, name):
    robot = load_robot(name)
    model, data = gravity_model(robot)
    p = make_plant(robot, config("realistic", actuator_lag={"enabled": False}, encoder={"enabled": False}))
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(inside(robot, 0.1), inside(robot, 0.9))
        qd = rng.uniform(-0.5, 0.5, robot.n) * robot.v_max
        tau = rng.uniform(-1, 1, robot.n) * robot.tau_max
        p.reset(q, qd)
        s = p.step(tau)
        qd_next = qd + DT * pin.aba(model, data, q, qd, tau)   # no friction in these robot files
        # 1e-8: full torques on the panda's light distal links reach ~2e3 rad/s^2, on which
        # PyBullet and Pinocchio agree to ~1e-9 relative (a 1e-9 rad/s velocity step difference)
        np.testing.assert_allclose(s.qd, qd_next, rtol=0, atol=1e-8)
        np.testing.assert_allclose(s.q, q + DT * qd_next, rtol=0, atol=1e-10)
    p.reset(inside(robot, 0.5))
    np.testing.assert_array_equal(p.step(3 * robot.tau_max).tau, robot.tau_max)
    np.testing.assert_array_equal(p.step(-3 * robot.tau_max).tau, -robot.tau_max)


def test_default_positions(tmp_path, three_r):
    assert not default_positions("puma560").any()   # the PUMA starts at zero, as it always did
    for name in ("ur5", "panda"):
        robot = load_robot(name)
        q = default_positions(robot)
        assert q.shape == (robot.n,) and robot.within_limits(q)
        if "start_joints" in robot.demo:
            np.testing.assert_array_equal(q, robot.demo["start_joints"])
    # without demo.start_joints: 0 where 0 is inside a joint's limits, else the middle of its range
    text = (tmp_path / "three_r.yaml").read_text().replace("min_position: -1.5, max_position: 1.5",
                                                           "min_position: 0.2, max_position: 1.6")
    (tmp_path / "three_r.yaml").write_text(text)
    robot = load_robot(tmp_path / "three_r.yaml")
    assert "start_joints" not in robot.demo and robot.q_min[1] == 0.2
    np.testing.assert_array_equal(default_positions(robot), [0.0, 0.9, 0.0])
    with Plant(robot, config("ideal")) as p:
        np.testing.assert_array_equal(p.state.q, [0.0, 0.9, 0.0])
        assert not p.state.limit_hit.any()


def test_plant_refuses_what_is_not_a_robot():
    with pytest.raises(TypeError, match="takes a Robot"):
        Plant(load_robot().table, load_sim_config(profile="ideal"))
    with pytest.raises(TypeError, match="not a path"):
        Plant(load_robot(), "/some/puma560.urdf")
    with pytest.raises(ValueError, match="nonexistent"):
        Plant("/nonexistent.yaml", load_sim_config(profile="ideal"))


# ---------------------------------------------------------------- a robot the suite does not ship

URDF_3R = """\
<?xml version="1.0"?>
<robot name="three_r">
  <link name="base"/>
  {links}
  <link name="tip"/>
  <joint name="j1" type="continuous">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit velocity="2.0" effort="40.0"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" velocity="2.0" effort="40.0"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="3.0" effort="15.0"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="l3"/><child link="tip"/><origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"""
LINK = """<link name="{name}">
    <inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
    <collision><geometry><box size="0.05 0.05 0.05"/></geometry></collision>
  </link>"""

ROBOT_3R = """\
name: three_r
description: a small 3R arm written by the test
urdf: three_r.urdf
base_link: base
tip_link: tip
joint_limits:
  j1: {has_position_limits: true, min_position: -2.0, max_position: 2.0,
       has_velocity_limits: true, max_velocity: 2.0, has_acceleration_limits: true, max_acceleration: 10.0,
       has_jerk_limits: true, max_jerk: 200.0, has_effort_limits: true, max_effort: 40.0}
  j2: {has_position_limits: true, min_position: -1.5, max_position: 1.5,
       has_velocity_limits: true, max_velocity: 2.0, has_acceleration_limits: true, max_acceleration: 10.0,
       has_jerk_limits: true, max_jerk: 200.0, has_effort_limits: true, max_effort: 30.0}
  j3: {has_position_limits: true, min_position: -2.5, max_position: 2.5,
       has_velocity_limits: true, max_velocity: 3.0, has_acceleration_limits: true, max_acceleration: 15.0,
       has_jerk_limits: true, max_jerk: 300.0, has_effort_limits: true, max_effort: 10.0}
actuators:
  j1: {armature: 0.2, viscous: 0.5, coulomb: [1.0, 0.8]}
  j2: {armature: 0.3, viscous: 0.4, coulomb: 1.2}
  j3: {armature: 0.1, viscous: 0.2, coulomb: 0.3}
"""


@pytest.fixture
def three_r(tmp_path):
    links = "\n  ".join(LINK.format(name=n, com=c, mass=m, i=i) for n, c, m, i in (
        ("l1", "0 0 0.1", 2.0, 0.01), ("l2", "0.15 0 0", 1.5, 0.008), ("l3", "0.12 0 0", 0.8, 0.004)))
    (tmp_path / "three_r.urdf").write_text(URDF_3R.format(links=links))
    (tmp_path / "three_r.yaml").write_text(textwrap.dedent(ROBOT_3R))
    return load_robot(tmp_path / "three_r.yaml")


def test_a_robot_file_written_here_runs(make_plant, three_r):
    robot = three_r
    assert robot.joint_names == ("j1", "j2", "j3") and robot.table is None
    p = make_plant(robot, config("realistic", encoder={"enabled": False}, actuator_lag={"enabled": False}))
    # the robot file's limits, not the URDF's: j1 (continuous in the URDF) and j2 (+-3 there)
    np.testing.assert_array_equal(p.q_min, robot.q_min)
    np.testing.assert_array_equal(p.q_max, robot.q_max)
    np.testing.assert_array_equal(p.tau_max, [40.0, 30.0, 10.0])
    assert 'name="j1" type="revolute"' in plant_urdf(robot)
    assert not p.state.q.any()   # 0 is inside every joint's limits
    # realistic = the robot's actuators: friction and armature are the file's
    qd = np.array([0.7, -0.4, 1.1])
    np.testing.assert_allclose(p.friction(qd), friction_torque(qd, robot.viscous, robot.coulomb_pos,
                                                                robot.coulomb_neg, p.config["friction"]["coulomb_tanh_width"]))
    np.testing.assert_allclose(robot.coulomb_pos, [1.0, 1.2, 0.3])
    np.testing.assert_allclose(robot.coulomb_neg, [0.8, 1.2, 0.3])
    model = pin.buildModelFromXML(plant_urdf(robot))
    model.armature = robot.armature.copy()
    data = model.createData()
    q, tau = np.array([0.3, 0.5, -0.7]), np.array([5.0, 12.0, -3.0])
    p.reset(q, qd)
    s = p.step(tau)
    qd_next = qd + DT * pin.aba(model, data, q, qd, tau - p.friction(qd))
    np.testing.assert_allclose(s.qd, qd_next, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.q, q + DT * qd_next, rtol=0, atol=1e-9)
    # gravity compensation holds it; saturation is at its effort limits
    q0 = np.array([0.4, 0.6, -0.8])
    p.reset(q0, tau=pin.computeGeneralizedGravity(model, data, q0))
    for _ in range(1000):
        s = p.step(pin.computeGeneralizedGravity(model, data, p.true_state.q))
    assert np.abs(p.true_state.q - q0).max() < 1e-6
    assert np.array_equal(p.step([100.0, -100.0, 100.0]).tau, [40.0, -30.0, 10.0])


def test_the_robot_files_position_limit_is_the_stop(make_plant, three_r):
    """j2 may go to +-3 by its URDF, the robot file says +-1.5: the arm rests on 1.5."""
    robot = three_r
    model = pin.buildModelFromXML(plant_urdf(robot))
    data = model.createData()
    p = make_plant(robot, config("ideal"))
    q = np.array([0.0, robot.q_max[1] - 0.02, 0.0])
    p.reset(q)
    for _ in range(400):
        s = p.step(pin.computeGeneralizedGravity(model, data, p.true_state.q) + np.array([0.0, 3.0, 0.0]))
    assert s.limit_hit[1] and not s.limit_hit[[0, 2]].any()
    assert abs(s.q[1] - robot.q_max[1]) < 1e-6
    with pytest.raises(ValueError, match="j2"):
        p.reset([0.0, 2.0, 0.0])   # inside the URDF's range, outside the robot's


def test_demo_start_joints_are_the_default(tmp_path, three_r):
    text = (tmp_path / "three_r.yaml").read_text() + "demo:\n  start_joints: [0.1, -0.2, 0.3]\n"
    (tmp_path / "three_r.yaml").write_text(text)
    robot = load_robot(tmp_path / "three_r.yaml")
    np.testing.assert_array_equal(default_positions(robot), [0.1, -0.2, 0.3])
    with Plant(robot, config("ideal")) as p:
        np.testing.assert_array_equal(p.state.q, [0.1, -0.2, 0.3])
    (tmp_path / "three_r.yaml").write_text(text.replace("[0.1, -0.2, 0.3]", "[0.1, -1.9, 0.3]"))
    with pytest.raises(ValueError, match="start_joints"):
        default_positions(load_robot(tmp_path / "three_r.yaml"))
    assert math.isfinite(default_positions(robot).sum())
