"""Every result that is not SUCCESSFUL says why (issue 20, item 5), on the Supervisor alone:
who canceled or preempted, at which sim time, and how far into the goal; refusals are
logged at WARN (the client's mistake), not ERROR."""
import re

from ct_pid_controller import feasibility as codes
from ct_pid_controller.supervisor import Goal
from test_supervisor import MS, Q0, finished, make, planned, started


def _at(text):
    """The sim time (ns) a reason names."""
    return round(float(re.search(r"at (\d+\.\d+) s \(sim time\)", text).group(1)) * 1e9)


def test_a_running_goal_canceled_names_the_client_the_time_and_the_stop():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("c", planned(Q0, Q0 + 0.5, duration=1.0)))
    arm.run(400)
    t_cancel = arm.t
    sup.cancel("c")
    f = finished(arm.run(2000))[0]
    assert f.code == codes.CANCELED
    assert f.reason.startswith("canceled by the client at ") and _at(f.reason) == t_cancel, f.reason
    into = float(re.search(r"(\d+\.\d+) s into its 1\.0000 s trajectory", f.reason).group(1))
    assert 0.39 <= into <= 0.4, f.reason
    assert f"holding at {f.t_ns * 1e-9:.6f} s" in f.reason


def test_a_waiting_goal_canceled_or_replaced_says_so_with_the_time():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("w", planned(Q0, Q0 + 0.1), start_ns=arm.t + 500 * MS))
    f = finished(sup.cancel("w"))[0]
    assert f.code == codes.CANCELED and "canceled by the client at" in f.reason and "before it started" in f.reason
    assert _at(f.reason) == arm.t
    sup.offer(Goal("a", planned(Q0, Q0 + 0.1), start_ns=arm.t + 500 * MS))
    f = finished(sup.offer(Goal("b", planned(Q0, Q0 + 0.1))))[0]
    assert f.code == codes.PREEMPTED and f.reason.startswith("preempted by goal b at ") and "before it started" in f.reason


def test_a_preempted_goal_names_the_goal_and_the_tick_that_took_over():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("a", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(300)
    q_mid = sup.desired_at(arm.t).q
    sup.offer(Goal("b", planned(q_mid, Q0, duration=1.0)))
    ev = arm.run(2)
    f = finished(ev)[0]
    assert f.goal_id == "a" and f.code == codes.PREEMPTED
    assert f.reason.startswith("preempted by goal b at ") and _at(f.reason) == sup.active.t0_ns == f.t_ns, f.reason
    assert "s into its 1.0000 s trajectory" in f.reason


def test_every_finished_reason_is_set_unless_successful_and_refusals_warn():
    sup = make()
    arm = started(sup)
    events = finished(sup.offer(Goal("far", planned(Q0 + 0.3, Q0 + 0.5))))
    sup.offer(Goal("ok", planned(Q0, Q0 + 0.1)))
    events += finished(arm.run(800))
    sup.offer(Goal("c", planned(Q0 + 0.1, Q0, duration=1.0)))
    arm.run(200)
    sup.cancel("c")
    events += finished(arm.run(2000))
    assert [f.code for f in events] == [codes.INVALID_GOAL, codes.SUCCESSFUL, codes.CANCELED]
    assert all(bool(f.reason) == (f.code != codes.SUCCESSFUL) for f in events), [(f.code, f.reason) for f in events]
    refused = [lvl for lvl, text in sup.logs if "refused" in text]
    assert refused == ["warn"], sup.logs
