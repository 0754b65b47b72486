"""The controller core on robots other than the PUMA: the UR5 and the Panda of config/robots,
and a 3-joint arm the suite does not ship (a URDF + robot file written here).

Oracles: Pinocchio's own rnea on ``robot.pin_model()`` with the robot's armature (the model),
a plain Pinocchio forward-dynamics integration (aba, semi-implicit Euler at 1 kHz) as the
plant (the law), the robot file's limits (the checks, the stop)."""
import textwrap

import numpy as np
import pinocchio as pin
import pytest

from ct_pid_controller import feasibility as codes
from ct_pid_controller.feasibility import GoalRefused, Limits, check_trajectory, model_dynamics
from ct_pid_controller.law import Controller, Friction, make_gains
from ct_pid_controller.model import build_model, friction_torque, tip_placement
from ct_pid_controller.stopping import plan_stop
from ct_pid_controller.supervisor import Finished, Goal, Supervisor, SupervisorConfig, Tolerances
from puma_description.robot import load_robot

DT = 1e-3
OMEGA = 40.0  # config/controller.yaml's natural_frequency
MS = 1_000_000
#: a perfect model tracks a quintic at 1 kHz within this (the PUMA's bound, test_law.py)
TRACKING_BOUND = 1e-4

TRI_URDF = """\
<?xml version="1.0"?>
<robot name="tri">
  <link name="world"/>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="5.0"/>
      <inertia ixx="0.05" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.1"/><mass value="3.0"/>
      <inertia ixx="0.02" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.2 0 0" rpy="0 0.1 0"/><mass value="2.0"/>
      <inertia ixx="0.004" iyy="0.03" izz="0.03" ixy="0.001" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link3">
    <inertial><origin xyz="0.15 0 0.01"/><mass value="1.0"/>
      <inertia ixx="0.002" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="world_to_base" type="fixed"><parent link="world"/><child link="base_link"/></joint>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="100" velocity="3"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/><origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-2.0" upper="2.0" effort="100" velocity="3"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="link3"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="100" velocity="3"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link3"/><child link="tool"/><origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
"""


def _limits(lo, hi, v, a, j, tau):
    return (f"{{has_position_limits: true, min_position: {lo}, max_position: {hi}, has_velocity_limits: true, "
            f"max_velocity: {v}, has_acceleration_limits: true, max_acceleration: {a}, has_jerk_limits: true, "
            f"max_jerk: {j}, has_effort_limits: true, max_effort: {tau}}}")


TRI_ROBOT = f"""\
name: tri
description: a 3-joint revolute arm written by test_robots.py
urdf: tri.urdf
base_link: base_link
tip_link: tool
joint_limits:
  j1: {_limits(-2.9, 2.9, 2.0, 10.0, 200.0, 60.0)}
  j2: {_limits(-1.9, 1.9, 2.0, 10.0, 200.0, 15.0)}
  j3: {_limits(-2.4, 2.4, 2.5, 12.0, 150.0, 30.0)}
actuators:
  j1: {{armature: 0.05, viscous: 0.5, coulomb: [0.8, 0.6]}}
  j2: {{armature: 0.08, viscous: 0.7, coulomb: 1.0}}
  j3: {{armature: 0.02, viscous: 0.2, coulomb: [0.3, 0.4]}}
"""


@pytest.fixture(scope="module")
def tri(tmp_path_factory):
    d = tmp_path_factory.mktemp("tri")
    (d / "tri.urdf").write_text(TRI_URDF)
    (d / "tri.yaml").write_text(TRI_ROBOT)
    return load_robot(d / "tri.yaml")


@pytest.fixture(scope="module", params=["ur5", "panda"])
def shipped(request):
    return load_robot(request.param)


def start_of(robot) -> np.ndarray:
    """A configuration well inside the position limits, away from the middle (not a singular pose)."""
    mid = 0.5 * (robot.q_min + robot.q_max)
    half = 0.5 * (robot.q_max - robot.q_min)
    return mid + 0.15 * np.minimum(half, 2.0) * np.where(np.arange(robot.n) % 2, -1.0, 1.0)


def quintic_goal(robot, q0, dq, T):
    """A rest-to-rest joint-space quintic q0 -> q0 + dq in T s as two knots (the controller's
    quintic Hermite of two rest knots is that quintic), checked against the robot's limits."""
    p = np.vstack([q0, q0 + dq])
    z = np.zeros_like(p)
    model, data = build_model(robot)
    names = list(robot.joint_names)
    return check_trajectory(names, names, [0.0, T], p, z, z, Limits.from_robot(robot),
                            model_dynamics(model, data, Friction.from_robot(robot)))


def plant_of(robot):
    """The plant: Pinocchio's model of the robot with its armature (not the controller's build)."""
    model = robot.pin_model()
    model.armature = np.asarray(robot.armature, dtype=float).copy()
    return model, model.createData()


def simulate(controller, plant, traj, q0, duration, plant_friction=None):
    """Lockstep loop: state at t_k -> command -> aba -> semi-implicit Euler step."""
    model, data = plant
    steps = int(round(duration / DT)) + 1
    t = np.arange(steps) * DT
    des = traj.sample(t)
    n = controller.n
    q, v = np.array(q0, float), np.zeros(n)
    e = np.empty((steps, n))
    tau = np.empty((steps, n))
    controller.reset(q)
    for k in range(steps):
        tau[k], sat, e[k], _ = controller.step(t[k], q, v, (des.q[k], des.qd[k], des.qdd[k]))
        assert not sat.any()
        applied = tau[k] if plant_friction is None else tau[k] - friction_torque(v, *plant_friction)
        v = v + DT * pin.aba(model, data, q, v, applied)
        q = q + DT * v
    return e, tau, q


# ------------------------------------------------------------------------- the model

def test_model_is_pinocchio_rnea_with_the_robots_armature(shipped):
    model, data = build_model(shipped)
    assert model.nq == model.nv == shipped.n
    assert tuple(model.names[1:]) == shipped.joint_names
    np.testing.assert_array_equal(model.armature, shipped.armature)
    ref, rdata = plant_of(shipped)
    rng = np.random.default_rng(shipped.n)
    for _ in range(20):
        q = rng.uniform(shipped.q_min, shipped.q_max)
        qd, qdd = rng.normal(size=(2, shipped.n))
        assert pin.rnea(model, data, q, qd, qdd).tobytes() == pin.rnea(ref, rdata, q, qd, qdd).tobytes()
    off, doff = build_model(shipped, armature=False)
    np.testing.assert_array_equal(off.armature, 0.0)


def test_tri_model_is_the_urdfs_rnea_plus_armature(tri):
    """The 3-joint file: its URDF read by Pinocchio on its own, plus the robot file's armature."""
    model, data = build_model(tri)
    assert tri.n == 3 and model.nv == 3 and tri.joint_names == ("j1", "j2", "j3")
    ref = pin.buildModelFromUrdf(str(tri.urdf_path))
    ref.armature = np.array([0.05, 0.08, 0.02])
    rdata = ref.createData()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd, qdd = rng.uniform(-1.5, 1.5, 3), rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(pin.rnea(model, data, q, qd, qdd), pin.rnea(ref, rdata, q, qd, qdd),
                                   rtol=0, atol=1e-12)
    off, doff = build_model(tri, armature=False)
    np.testing.assert_allclose(pin.crba(model, data, np.zeros(3)) - pin.crba(off, doff, np.zeros(3)),
                               np.diag(tri.armature), atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "tri"])
def test_payload_is_a_point_mass_in_the_tip_frame(name, tri):
    robot = tri if name == "tri" else load_robot(name)
    m, com = 1.5, np.array([0.01, -0.02, 0.05])
    ref, dref = build_model(robot)
    pay, dpay = build_model(robot, payload_mass=m, payload_com=com)
    tip = tip_placement(pay, robot)
    np.testing.assert_allclose(tip.homogeneous, robot.tip_offset, atol=1e-12)  # the robot's own kinematics
    last = pay.getJointId(robot.joint_names[-1])
    g0 = np.linalg.norm(pay.gravity.linear)

    def height(q):  # world z of the payload point
        pin.forwardKinematics(pay, dpay, q)
        return dpay.oMi[last].act(tip.act(com))[2]

    q = start_of(robot)
    h, eye = 1e-6, np.eye(robot.n)
    grad = np.array([(height(q + h * eye[i]) - height(q - h * eye[i])) / (2 * h) for i in range(robot.n)])
    extra = pin.computeGeneralizedGravity(pay, dpay, q) - pin.computeGeneralizedGravity(ref, dref, q)
    np.testing.assert_allclose(extra, m * g0 * grad, rtol=0, atol=1e-7)


# --------------------------------------------------------------------------- the law

def test_law_closes_the_loop_on_aba(shipped):
    """A 0.8 s quintic of 0.2-0.3 rad per joint on a plain Pinocchio plant: |e| < 1e-4 rad
    throughout (the PUMA's bound), at rest on the goal afterwards."""
    q0 = start_of(shipped)
    dq = np.resize([0.3, -0.25, 0.2, 0.3, -0.3, 0.25, 0.3], shipped.n)
    traj = quintic_goal(shipped, q0, dq, 0.8)
    model, data = build_model(shipped)
    c = Controller(model, data, make_gains(OMEGA, shipped.n), shipped.tau_max, integral_limit=0.005,
                   friction=Friction.from_robot(shipped))
    e, tau, q = simulate(c, plant_of(shipped), traj, q0, traj.duration + 0.3)
    print(shipped.name, "max|e| =", np.abs(e).max())
    assert np.abs(e).max() < TRACKING_BOUND
    np.testing.assert_allclose(q, q0 + dq, atol=1e-6)
    assert np.all(np.abs(tau) <= shipped.tau_max)


def test_tri_law_with_friction_compensation_on_a_plant_with_friction(tri):
    q0 = np.array([0.3, -0.4, 0.8])
    dq = np.array([0.5, 0.4, -0.6])
    traj = quintic_goal(tri, q0, dq, 1.0)
    plant = plant_of(tri)
    plant_friction = (tri.viscous, tri.coulomb_pos, tri.coulomb_neg)
    runs = {}
    for label, fr in (("compensated", Friction.from_robot(tri)), ("not", None)):
        model, data = build_model(tri)
        c = Controller(model, data, make_gains(OMEGA, tri.n), tri.tau_max, integral_limit=0.005, friction=fr)
        runs[label] = simulate(c, plant, traj, q0, traj.duration + 0.5, plant_friction)
    e, _, q = runs["compensated"]
    print("tri max|e| with / without friction compensation:", np.abs(e).max(), np.abs(runs["not"][0]).max())
    assert np.abs(e).max() < 3e-4  # the smoothed Coulomb sign of the feedforward vs the plant's sign
    assert np.abs(e).max() < 0.2 * np.abs(runs["not"][0]).max()
    assert np.abs(e[-1]).max() < TRACKING_BOUND


def test_gains_for_n_joints(tri):
    g = make_gains(10.0, tri.n, kp=[100.0, -1.0, 50.0], ki=[0.0])
    np.testing.assert_allclose(g.kp, [100.0, 300.0, 50.0])
    np.testing.assert_allclose(g.ki, 0.0)
    with pytest.raises(ValueError, match=r"one per joint \(3\)"):
        make_gains(10.0, tri.n, kv=[1.0] * 6)


# ------------------------------------------------------------------------ the checks

def test_a_move_over_pandas_jerk_limit_is_refused_naming_the_joint():
    panda = load_robot("panda")
    names = list(panda.joint_names)
    q0 = start_of(panda)
    T, D = 0.015, 2.5e-4  # peak jerk 60 D / T^3 = 4444 rad/s^3, acceleration 5.77 D / T^2 = 6.4 rad/s^2
    j2 = names.index("panda_joint2")  # j_max 3750 rad/s^3 (a_max 7.5)
    assert 60 * D / T**3 > panda.j_max[j2] * 1.01 and 5.7735 * D / T**2 < panda.a_max[j2]
    with pytest.raises(GoalRefused) as e:
        quintic_goal(panda, q0, np.eye(panda.n)[j2] * D, T)
    assert e.value.code == codes.INVALID_GOAL
    assert e.value.reason.startswith("jerk of panda_joint2 is 4444.44 rad/s^3 at t = 0 s"), e.value.reason
    assert "limit 3750 rad/s^3" in e.value.reason
    # the same move on panda_joint1 (j_max 7500) is within its limits
    quintic_goal(panda, q0, np.eye(panda.n)[0] * D, T)


def test_tri_checks_use_its_limits(tri):
    names = list(tri.joint_names)
    q0 = np.zeros(3)
    with pytest.raises(GoalRefused, match=r"^position of j2 is 1\.95 rad .* limit 1\.9 rad"):
        quintic_goal(tri, q0, np.array([0.0, 1.95, 0.0]), 3.0)
    # 1.875 D / T peak velocity: 2.6 rad/s on j3, whose v_max is 2.5 (its URDF says 3)
    with pytest.raises(GoalRefused, match=r"^velocity of j3 is 2\.52.* rad/s .* limit 2\.5 rad/s"):
        quintic_goal(tri, q0, np.array([0.0, 0.0, 2.08]), 1.5)
    # j2 out of rest against gravity (9.3 N m) at 9.5 rad/s^2 (a_max 10): about 16 N m, its
    # max_effort is 15 (its URDF says 100; the check allows limit_slack, 1 %)
    with pytest.raises(GoalRefused, match=r"^torque of j2 is 15\.\d+ N m .* beyond its limit 15\.15 N m"):
        quintic_goal(tri, q0, np.array([0.0, 0.5, 0.0]), 0.55)
    quintic_goal(tri, q0, np.array([0.0, 0.5, 0.0]), 0.75)  # slower: within
    with pytest.raises(GoalRefused, match=r"unknown joint names \['j4'\]") as e:
        check_trajectory(["j1", "j2", "j4"], names, [0.0], np.zeros((1, 3)), limits=Limits.from_robot(tri))
    assert e.value.code == codes.INVALID_JOINTS


# ------------------------------------------------------------- the supervisor, the stop

def tri_supervisor(tri):
    model, data = build_model(tri)
    ctl = Controller(model, data, make_gains(OMEGA, tri.n), tri.tau_max, integral_limit=0.005,
                     friction=Friction.from_robot(tri), max_dt=2 * DT)
    n = tri.n
    tol = Tolerances(np.full(n, 0.05), np.full(n, np.inf), np.full(n, 0.01), np.full(n, 0.05), 0.5)
    return Supervisor(ctl, SupervisorConfig(tol, tri.v_max, tri.a_max, tri.j_max))


def run(sup, plant, t_ns, q, v, ticks, plant_friction):
    events = []
    for _ in range(ticks):
        t_ns += MS
        tk = sup.tick(t_ns, q, v)
        events += tk.events
        v = v + DT * pin.aba(*plant, q, v, tk.command - friction_torque(v, *plant_friction))
        q = q + DT * v
    return t_ns, q, v, events


def test_tri_supervisor_runs_a_goal_and_a_cancel_stops_within_its_limits(tri):
    plant = plant_of(tri)
    fr = (tri.viscous, tri.coulomb_pos, tri.coulomb_neg)
    sup = tri_supervisor(tri)
    q0 = np.array([0.3, -0.4, 0.8])
    t, q, v, _ = run(sup, plant, 0, q0, np.zeros(3), 5, fr)
    sup.offer(Goal("a", quintic_goal(tri, sup.desired_at(t).q, np.array([0.5, 0.4, -0.6]), 1.0)))
    t, q, v, events = run(sup, plant, t, q, v, 1200, fr)
    done = [e for e in events if isinstance(e, Finished)]
    assert [(f.goal_id, f.outcome) for f in done] == [("a", "succeeded")], done
    assert done[0].max_abs_error.shape == (3,) and done[0].max_abs_error.max() < 3e-4
    # a cancel mid-motion: the smooth stop under the robot's v/a/j limits, then at rest
    sup.offer(Goal("b", quintic_goal(tri, sup.desired_at(t).q, np.array([-0.8, -0.6, 0.9]), 1.2)))
    t, q, v, _ = run(sup, plant, t, q, v, 500, fr)
    d = sup.controller.last_desired
    stop = plan_stop(d.q, d.qd, d.qdd, tri.v_max, tri.a_max, tri.j_max)
    assert stop.within_limits and stop.T > 0
    s = stop.trajectory.derivatives(np.linspace(0.0, stop.T, 400), 3)
    for k, lim in ((1, tri.v_max), (2, tri.a_max), (3, tri.j_max)):
        assert np.all(np.abs(s[k]) <= lim * (1 + 1e-9)), k
    assert sup.cancel("b") == []
    t, q, v, events = run(sup, plant, t, q, v, int(stop.T / DT) + 50, fr)
    done = [e for e in events if isinstance(e, Finished)]
    assert [(f.goal_id, f.outcome) for f in done] == [("b", "canceled")], done
    assert sup.mode == "holding"
    t, q, v, events = run(sup, plant, t, q, v, 500, fr)
    assert events == []
    # held where the stop ended (the velocity chatters by a few mrad/s there: the plant's Coulomb
    # sign is discontinuous at rest in this explicit integration)
    np.testing.assert_allclose(q, stop.final_state().q, atol=1e-4)
