"""Record ROS 2 topics to MCAP (profile ros2, schemas in ros2msg, CDR payloads)
as ``ros2 bag record -s mcap`` would, so that ``ros2 bag`` and Foxglove read it.

The payloads are the serialized CDR bytes from rclpy ``raw=True`` subscriptions,
stored untouched; the schema text is the ``.msg`` definition with its
dependencies appended after ``=====`` separators (rosbag2's ros2msg layout),
read from the ``share/<pkg>/msg/*.msg`` files on ``AMENT_PREFIX_PATH``.

Why a writer process: an MCAP file is readable by the standard reader
(``mcap.reader.make_reader``) only once its summary and footer are written, and a
process killed with SIGKILL writes nothing more. So ``McapRecorder`` hands every
message, framed, through a pipe to a small writer process (``python -m
minjerk_bringup.recording PATH``) in its own session, which owns the file. When the
recording process ends, however it ends, the pipe's write end closes; the writer
reads what is left in the pipe, finishes the file (chunks, summary, footer) and
exits. Each message is written to the pipe at once (no buffer in the recording
process), so a SIGKILL of the recording process loses at most the one message
being written at that instant (an incomplete last frame is dropped). What this
does not survive: a SIGKILL of the writer process itself (or a power cut): then the
file has no footer, and only a stream reader recovers its completed chunks.
"""
from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import struct
import subprocess
import sys

from mcap.writer import CompressionType, Writer

_PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
}
SEPARATOR = "=" * 80


def _msg_file(pkg: str, name: str) -> pathlib.Path:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        p = pathlib.Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if p.exists():
            return p
    raise FileNotFoundError(f"no definition for {pkg}/msg/{name} on AMENT_PREFIX_PATH")


def _dependencies(pkg: str, text: str):
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2:
            continue
        ftype = re.sub(r"(\[.*?\]|<=\d+)$", "", words[0])
        if ftype in _PRIMITIVES or ftype.startswith(("string<", "wstring<")):
            continue  # constants are primitives too
        dep_pkg, dep_name = ftype.split("/")[0], ftype.split("/")[-1]
        yield (dep_pkg if "/" in ftype else pkg), dep_name


def message_definition(type_name: str) -> str:
    """ros2msg text for e.g. ``sensor_msgs/msg/JointState``."""
    pkg, _, name = type_name.split("/")
    main = _msg_file(pkg, name).read_text()
    parts, seen, todo = [main], set(), list(_dependencies(pkg, main))
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_file(*dep).read_text()
        parts.append(f"{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text}")
        todo.extend(_dependencies(dep[0], text))
    return "\n".join(parts)


def type_name_of(msg_class) -> str:
    mod = msg_class.__module__.split(".")  # e.g. sensor_msgs.msg._joint_state
    return f"{mod[0]}/msg/{msg_class.__name__}"


_FRAME = struct.Struct("<BI")          # kind, payload length
_MESSAGE = struct.Struct("<IQQ")       # channel id, log time (ns), publish time (ns)
_CHANNEL, _DATA, _METADATA = 1, 2, 3


class McapRecorder:
    """Write raw CDR messages of several topics into one MCAP file, through a writer
    process that finishes the file even when this process is killed (module docstring).

    ``McapRecorder(path)``; ``add_topic(topic, type_name)``; ``write(topic, data,
    log_time_ns)``; ``close()`` (waits until the file is finished). ``count``: messages
    handed to the writer. Create it before starting threads (it forks).
    """

    def __init__(self, path, chunk_size: int = 1 << 20):
        self.path = str(path)
        read_end, self._fd = os.pipe()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "minjerk_bringup.recording", self.path, str(int(chunk_size))],
                stdin=read_end, start_new_session=True)  # own session: a Ctrl-C of ours is not its
        except BaseException:
            os.close(self._fd)
            raise
        finally:
            os.close(read_end)
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.count = 0
        self.error: str | None = None

    def _send(self, kind: int, *parts: bytes) -> None:
        if self._fd is None or self.error is not None:
            return
        size = sum(len(x) for x in parts)
        view = memoryview(b"".join((_FRAME.pack(kind, size), *parts)))
        try:
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as e:  # the writer is gone: say so once, keep the caller running
            self.error = f"recording to {self.path} stopped: the writer process is gone ({e})"
            print(f"minjerk: {self.error}", file=sys.stderr)

    def add_topic(self, topic: str, type_name: str) -> int:
        cid = len(self._channels) + 1
        definition = message_definition(type_name)  # here, so that a missing type fails at once
        self._send(_CHANNEL, json.dumps({"id": cid, "topic": topic, "type": type_name,
                                         "definition": definition}).encode())
        self._channels[topic] = cid
        self._seq[cid] = 0
        return cid

    def add_metadata(self, name: str, values: dict) -> None:
        """An MCAP metadata record (string keys and values): what ran (robot, plant, ...)."""
        self._send(_METADATA, json.dumps({"name": name, "data": {str(k): str(v) for k, v in values.items()}}).encode())

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None):
        cid = self._channels[topic]
        self._seq[cid] += 1
        self._send(_DATA, _MESSAGE.pack(cid, log_time_ns,
                                        log_time_ns if publish_time_ns is None else publish_time_ns), bytes(data))
        self.count += 1

    def close(self, timeout: float = 60.0):
        """Close the pipe and wait until the writer has finished the file."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
            try:
                self._proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self._proc.terminate()   # it finishes the file on SIGTERM too
                self._proc.wait(timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _read_exactly(stream, n: int) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        chunk = stream.read(n - len(buf))
        if not chunk:
            return None  # end of the pipe (possibly inside a frame: that frame is dropped)
        buf += chunk
    return bytes(buf)


def write_from(stream, path: str, chunk_size: int = 1 << 20) -> int:
    """The writer process's loop: frames from ``stream`` into ``path`` until the end of
    the stream; the file is finished (summary, footer) whatever happens. Returns the
    number of messages written."""
    count = 0
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="minjerk")
        schemas: dict[str, int] = {}
        channels: dict[int, int] = {}
        seq: dict[int, int] = {}
        try:
            while True:
                head = _read_exactly(stream, _FRAME.size)
                if head is None:
                    break
                kind, size = _FRAME.unpack(head)
                body = _read_exactly(stream, size)
                if body is None:
                    break
                if kind == _CHANNEL:
                    c = json.loads(body)
                    if c["type"] not in schemas:
                        schemas[c["type"]] = w.register_schema(name=c["type"], encoding="ros2msg",
                                                               data=c["definition"].encode())
                    channels[c["id"]] = w.register_channel(topic=c["topic"], message_encoding="cdr",
                                                           schema_id=schemas[c["type"]])
                    seq[c["id"]] = 0
                elif kind == _METADATA:
                    m = json.loads(body)
                    w.add_metadata(m["name"], m["data"])
                elif kind == _DATA:
                    cid, log_time, publish_time = _MESSAGE.unpack_from(body)
                    seq[cid] += 1
                    w.add_message(channel_id=channels[cid], log_time=log_time, publish_time=publish_time,
                                  data=body[_MESSAGE.size:], sequence=seq[cid])
                    count += 1
        finally:
            w.finish()
    return count


def _writer_main(argv) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the recording process decides when we end

    def _term(signum, frame):
        raise SystemExit(0)   # unwinds into write_from's finally: the file is finished

    signal.signal(signal.SIGTERM, _term)
    path = argv[0]
    chunk = int(argv[1]) if len(argv) > 1 else 1 << 20
    write_from(sys.stdin.buffer, path, chunk)
    return 0


if __name__ == "__main__":
    sys.exit(_writer_main(sys.argv[1:]))
