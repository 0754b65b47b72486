"""validate_trajectory: what it refuses, and why; reordering by joint name."""
import numpy as np
import pytest

from ct_pid_controller.sampling import Trajectory, validate_trajectory

NAMES = [f"joint_{i}" for i in range(1, 7)]
Q_NOW = np.array([0.1, 0.2, -0.3, 0.4, -0.5, 0.6])


def good(K=5):
    times = np.linspace(0.0, 1.0, K)
    pos = Q_NOW + np.outer(times, np.arange(1.0, 7.0)) * 0.1
    vel = np.tile(np.arange(1.0, 7.0) * 0.1, (K, 1))
    acc = np.zeros((K, 6))
    return times, pos, vel, acc


def check(names=NAMES, times=None, pos=None, vel=None, acc=None, q_now=Q_NOW, tol=0.01, **kw):
    t0, p0, v0, a0 = good()
    return validate_trajectory(names, NAMES, t0 if times is None else times,
                               p0 if pos is None else pos, v0 if vel is None else vel,
                               a0 if acc is None else acc, q_now, tol, **kw)


def test_accepts_and_reorders_by_name():
    times, pos, vel, acc = good()
    perm = [3, 0, 5, 1, 4, 2]
    traj = validate_trajectory([NAMES[i] for i in perm], NAMES, times, pos[:, perm], vel[:, perm],
                               acc[:, perm], Q_NOW, 0.01)
    assert isinstance(traj, Trajectory)
    assert traj.joint_names == tuple(NAMES)
    np.testing.assert_array_equal(traj.positions, pos)
    np.testing.assert_array_equal(traj.velocities, vel)


@pytest.mark.parametrize("names, match", [
    (NAMES[:5] + ["elbow"], r"unknown joint names \['elbow'\]"),
    (NAMES[:5], r"lacks joints \['joint_6'\]"),
    (NAMES[:5] + ["joint_1"], r"duplicate joint names in the trajectory: \['joint_1'\]"),
])
def test_refuses_bad_joint_names(names, match):
    times, pos, vel, acc = good()
    with pytest.raises(ValueError, match=match):
        validate_trajectory(names, NAMES, times, pos[:, :len(names)], vel[:, :len(names)],
                            acc[:, :len(names)], Q_NOW, 0.01)


def test_refuses_times_not_strictly_increasing():
    times = np.array([0.0, 0.25, 0.25, 0.75, 1.0])
    with pytest.raises(ValueError, match="strictly increasing: point 2 at 0.25 s does not follow point 1"):
        check(times=times)
    with pytest.raises(ValueError, match="strictly increasing"):
        check(times=times[::-1].copy())
    with pytest.raises(ValueError, match=">= 0"):
        check(times=np.linspace(-1.0, 0.0, 5))


@pytest.mark.parametrize("field", ["times", "pos", "vel", "acc"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_refuses_non_finite_values(field, bad):
    arrays = dict(zip(("times", "pos", "vel", "acc"), good()))
    arr = arrays[field].copy()
    arr[(3,) if arr.ndim == 1 else (3, 2)] = bad
    with pytest.raises(ValueError, match="finite"):
        check(**{field: arr})


def test_refuses_missing_or_ragged_fields():
    times, pos, vel, acc = good()
    with pytest.raises(ValueError, match="no velocities"):
        check(vel=np.zeros((0, 6)))
    with pytest.raises(ValueError, match="no accelerations"):
        validate_trajectory(NAMES, NAMES, times, pos, vel, None, Q_NOW, 0.01)
    with pytest.raises(ValueError, match=r"shape \(5, 6\), got \(4, 6\)"):
        check(pos=pos[:4])
    with pytest.raises(ValueError, match="no points"):
        check(times=np.zeros(0), pos=np.zeros((0, 6)), vel=np.zeros((0, 6)), acc=np.zeros((0, 6)))


def test_refuses_a_start_away_from_the_current_state():
    q_now = Q_NOW.copy()
    q_now[2] += 0.05
    with pytest.raises(ValueError, match=r"starts 0.05 rad away from the current state at joint_3"):
        check(q_now=q_now)
    check(q_now=q_now, tol=0.06)  # within a looser tolerance


def test_refuses_positions_outside_the_joint_limits(table):
    with pytest.raises(ValueError, match="outside the joint limits"):
        check(q_min=table.q_min, q_max=np.full(6, 0.5))
    check(q_min=table.q_min, q_max=table.q_max)
