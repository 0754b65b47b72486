"""Rewrite the paths the ROS 2 wheels' exported CMake files hard-code.

The wheels were built under /opt/python/cp311-cp311; their CMake exports name
that interpreter's include dirs, which do not exist here, so rosidl's Python
generator fails to compile the interfaces. Idempotent: run after every install.
"""
import pathlib
import sys
import sysconfig

import numpy

BUILDER = "/opt/python/cp311-cp311"
REWRITES = {
    f"{BUILDER}/include/python3.11": sysconfig.get_paths()["include"],
    f"{BUILDER}/lib/python3.11/site-packages/numpy/_core/include": numpy.get_include(),
}


def main() -> int:
    share = pathlib.Path(sys.prefix) / "share"
    changed = 0
    for path in share.glob("*/cmake/*.cmake"):
        text = path.read_text()
        new = text
        for old, repl in REWRITES.items():
            new = new.replace(old, repl)
        if new != text:
            path.write_text(new)
            changed += 1
    left = [p for p in share.glob("*/cmake/*.cmake") if BUILDER + "/" in p.read_text()
            and any(k in p.read_text() for k in REWRITES)]
    if left:
        print(f"fix_wheel_cmake: paths still unresolved in {left}", file=sys.stderr)
        return 1
    print(f"fix_wheel_cmake: rewrote {changed} CMake export(s) under {share}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
