"""Controller -> simulator -> errors, as separate processes (launch-less), driven through the
controller's ExecuteTrajectory action and its topic input.

Every test brings the nodes up with minjerk_bringup's Bringup (the same code as
``./minjerk bringup``) on its own ROS domain; trajectories come from the planner's core
(``minjerk_planner.planning.plan``) and go to the controller as action goals."""
import numpy as np
import pytest

from minjerk_bringup.bringup import Bringup
from minjerk_bringup.common import PAPER_GOAL, PAPER_START
from minjerk_common import names as N
from minjerk_common.stamps import to_ns
from minjerk_planner import kinematics
from minjerk_planner.planning import MotionRequest, plan
from puma_description import load_table
from test_action import Client, trajectory_msg

TABLE = load_table()
CONFIGURATION = "right up flip"


def start_joints():
    T = kinematics.pose_from_pnoa(*(PAPER_START[k] for k in "pnoa"))
    return kinematics.ikine(T, TABLE, configuration=CONFIGURATION)[0]


def paper_plan(kind, duration=1.8):
    return plan(MotionRequest(start_joints=start_joints(), kind=kind, sample_period=0.001, duration=duration,
                              goal_pose=tuple(np.asarray(PAPER_GOAL[k], float) for k in "pnoa"),
                              configuration=CONFIGURATION), TABLE)


class Procs:
    """Bringup's children in the shape Client checks (alive, name, output)."""

    def __init__(self, b):
        self.b = b

    def __iter__(self):
        for c in self.b.children:
            yield type("P", (), {"name": c.name, "alive": lambda self, c=c: c.popen.poll() is None,
                                 "output": lambda self, c=c: c.tail(60)})()


@pytest.fixture
def suite(ros_domain, tmp_path, rclpy_node):
    made = []

    def _suite(plant="ideal", mode="lockstep", extra=None, all_states=False):
        b = Bringup(plant=plant, mode=mode, log_dir=str(tmp_path), echo=None, extra=extra or {})
        b.start()
        made.append(b)
        c = Client(rclpy_node, Procs(b), all_states=all_states)
        c.b = b
        c.ready()
        c.reset(start_joints())
        return c

    yield _suite
    for b in made:
        b.stop()


def _run(c, p, kind, hold=0.5):
    gh = c.send(trajectory_msg(p), kind=kind)
    res = c.result(gh, 120).result
    t_end = to_ns(res.summary.header.stamp)
    c.wait(lambda: c.errors and to_ns(c.errors[-1].header.stamp) >= t_end + int(hold * 1e9), 60, "the hold")
    return gh, res


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_ideal_plant_exact_model_tracks_within_1e3(suite, kind):
    c = suite(plant="ideal")
    p = paper_plan(kind)
    gh, res = _run(c, p, kind)
    s = res.summary
    assert res.error_code == res.SUCCESSFUL and s.outcome == "succeeded" and s.kind == kind, res.error_string
    assert max(s.max_abs_error) < 1e-3, list(s.max_abs_error)
    assert s.samples >= 0.95 * p.duration * 1000  # ticks actually ran at 1 kHz sim time


def test_summary_agrees_with_error_stream(suite):
    c = suite(plant="realistic")
    n0 = len(c.errors)
    gh, res = _run(c, paper_plan("cartesian_triangular"), "cartesian_triangular", hold=0.05)
    s = res.summary
    assert res.error_code == res.SUCCESSFUL, res.error_string
    moving = [m for m in c.errors[n0:] if m.trajectory_time >= 0]
    e = np.array([m.position_error for m in moving])
    tau = np.array([m.commanded_effort for m in moving])
    assert len(moving) == s.samples
    np.testing.assert_allclose(np.abs(e).max(0), s.max_abs_error, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.sqrt((e ** 2).mean(0)), s.rms_error, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(np.abs(tau).max(0), s.peak_effort, rtol=1e-12)


def test_payload_mismatch_with_integral_action_converges(suite):
    # The controller believes a 2 kg payload the plant does not carry.
    c = suite(plant="ideal", extra={"ct_pid_controller": ["-p", "payload_mass:=2.0"]})
    gh, res = _run(c, paper_plan("min_energy"), "min_energy", hold=0.6)
    assert max(res.summary.max_abs_error) > 1e-4  # the mismatch is real: it shows during the motion
    t_end = to_ns(res.summary.header.stamp)
    after = [m for m in c.errors if to_ns(m.header.stamp) >= t_end + 500_000_000]
    assert after and max(np.abs(m.position_error).max() for m in after) < 1e-4


def test_refused_topic_trajectory_leaves_arm_holding(suite):
    from trajectory_msgs.msg import JointTrajectory

    c = suite(plant="realistic")
    p = paper_plan("min_energy")
    gh, res = _run(c, p, "min_energy", hold=0.05)
    pub = c.node.create_publisher(JointTrajectory, N.CONTROLLER_TRAJECTORY, 10)
    c.wait(lambda: pub.get_subscription_count() > 0, 10, "the controller's subscription")
    bad = paper_plan("min_energy")
    bad.q = bad.q + 0.5  # starts 0.5 rad away from where the arm is: must be refused
    n_sum, n_err = len(c.summaries), len(c.errors)
    pub.publish(trajectory_msg(bad))
    c.wait(lambda: len(c.summaries) > n_sum, 30, "the refusal on the summary topic")
    s = c.summaries[-1]
    assert s.outcome == "rejected" and s.error_code == -1 and "away from" in s.error_string and s.goal_id == ""
    t = c.now_ns
    c.wait(lambda: to_ns(c.errors[-1].header.stamp) > t + 500_000_000, 60, "0.5 s of holding")
    after = c.errors[n_err:]
    assert all(m.trajectory_time < 0 for m in after), "a trajectory started although it was refused"
    assert max(np.abs(m.position_error).max() for m in after) < 1e-3  # still holding the goal


def test_killing_the_controller_brakes_the_sim(suite):
    c = suite(plant="realistic", mode="realtime", all_states=True)
    p = plan(MotionRequest(start_joints=start_joints(), goal_joints=start_joints() + 0.3, kind="min_energy",
                           sample_period=0.001, duration=2.0), TABLE)
    gh = c.send(trajectory_msg(p), kind="min_energy")
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.5, 30, "the motion")
    ctrl = next(ch for ch in c.b.children if ch.name == "ct_pid_controller")
    ctrl.popen.kill()
    ctrl.popen.wait(5)
    c.procs = []  # the controller is dead on purpose
    t_kill = c.now_ns  # sim time (realtime mode: it goes on without the controller)
    c.wait(lambda: c.states and to_ns(c.states[-1].header.stamp) > t_kill + 2_000_000_000, 30, "2 s after the kill")
    # after the command timeout the arm is braked: at rest, not falling (judged by stamps:
    # this process may receive states late)
    tail = [m for m in c.states if to_ns(m.header.stamp) > t_kill + 1_000_000_000]
    assert len(tail) > 100, "the sim stopped publishing"
    q = np.array([m.position for m in tail])
    v = np.array([m.velocity for m in tail])
    assert np.abs(v).max() < 1e-6
    assert np.ptp(q, axis=0).max() < 1e-6
