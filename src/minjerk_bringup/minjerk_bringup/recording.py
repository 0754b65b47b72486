"""Record ROS 2 topics to MCAP (profile ros2, schemas in ros2msg, CDR payloads)
as ``ros2 bag record -s mcap`` would, so that ``ros2 bag`` and Foxglove read it.

The payloads are the serialized CDR bytes from rclpy ``raw=True`` subscriptions,
stored untouched; the schema text is the ``.msg`` definition with its
dependencies appended after ``=====`` separators (rosbag2's ros2msg layout),
read from the ``share/<pkg>/msg/*.msg`` files on ``AMENT_PREFIX_PATH``.
"""
from __future__ import annotations

import os
import pathlib
import re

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


class McapRecorder:
    """Write raw CDR messages of several topics into one MCAP file."""

    def __init__(self, path):
        self.path = str(path)
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, compression=CompressionType.ZSTD)
        self._w.start(profile="ros2", library="minjerk")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.count = 0

    def add_topic(self, topic: str, type_name: str) -> int:
        if type_name not in self._schemas:
            self._schemas[type_name] = self._w.register_schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode())
        cid = self._w.register_channel(topic=topic, message_encoding="cdr",
                                       schema_id=self._schemas[type_name])
        self._channels[topic] = cid
        self._seq[cid] = 0
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None):
        cid = self._channels[topic]
        self._seq[cid] += 1
        self._w.add_message(channel_id=cid, log_time=log_time_ns, data=data,
                            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                            sequence=self._seq[cid])
        self.count += 1

    def close(self):
        if self._f is not None:
            self._w.finish()
            self._f.close()
            self._f = None
