"""The MCAP recording survives a SIGKILL of the process that records: the standard
reader (mcap.reader.make_reader + mcap_ros2's decoder) reads every message that was
handed to the recorder."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

RECORDING_PROCESS = textwrap.dedent("""
    import sys, time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from minjerk_bringup.recording import McapRecorder

    rec = McapRecorder(sys.argv[1], chunk_size=4096)   # small chunks: many of them
    rec.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    n = int(sys.argv[2])
    for k in range(n):
        m = JointState(name=["joint_1"], position=[k * 1e-3])
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        rec.write("/joint_states", serialize_message(m), 1_000_000_000 + k)
    print(f"wrote {rec.count}", flush=True)
    time.sleep(600)                                       # killed here, the file still open
""")


def read_all(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        msgs = [(channel.topic, msg.log_time, ros) for _, channel, msg, ros in reader.iter_decoded_messages()]
    return summary, msgs


def wait_readable(path, timeout=15.0):
    deadline = time.monotonic() + timeout
    while True:
        try:
            return read_all(path)
        except Exception:  # noqa: BLE001 - not finished yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


@pytest.mark.parametrize("n", [1, 5000])
def test_sigkill_of_the_recording_process_leaves_a_readable_mcap(tmp_path, n):
    path = tmp_path / "killed.mcap"
    p = subprocess.Popen([sys.executable, "-c", RECORDING_PROCESS, str(path), str(n)],
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == f"wrote {n}"
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(10)
    assert p.returncode == -signal.SIGKILL
    summary, msgs = wait_readable(path)
    assert summary is not None and summary.statistics.message_count == n
    if n > 1:
        assert len(summary.chunk_indexes) > 10, "bounded chunks"
    assert [m[1] for m in msgs] == [1_000_000_000 + k for k in range(n)]
    assert all(topic == "/joint_states" for topic, _, _ in msgs)
    last = msgs[-1][2]
    assert last.position[0] == pytest.approx((n - 1) * 1e-3) and last.name == ["joint_1"]
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == divmod((n - 1) * 1_000_000, 1_000_000_000)


def test_close_finishes_the_file_and_a_missing_type_fails_at_once(tmp_path):
    from minjerk_bringup.recording import McapRecorder

    rec = McapRecorder(tmp_path / "closed.mcap")
    with pytest.raises(FileNotFoundError, match="no_such_pkg/msg/Thing"):
        rec.add_topic("/x", "no_such_pkg/msg/Thing")
    rec.add_topic("/robot_description", "std_msgs/msg/String")
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    rec.write("/robot_description", serialize_message(String(data="<robot/>")), 5)
    rec.close()
    summary, msgs = read_all(tmp_path / "closed.mcap")
    assert summary.statistics.message_count == 1 and msgs[0][2].data == "<robot/>"
    assert summary.schemas[1].name == "std_msgs/msg/String" and summary.schemas[1].encoding == "ros2msg"
