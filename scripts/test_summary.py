"""Sum up the JUnit files colcon test left under build/ into one closing line.

`colcon test` exits 0 even when tests fail, and prints one pytest line per
package; this prints "Summary: N passed, M failed, K skipped" and exits 1 when
anything failed or errored, or when no test ran at all.
"""
import pathlib
import sys
import xml.etree.ElementTree as ET


def main(build: str) -> int:
    tests = failures = errors = skipped = 0
    files = sorted(pathlib.Path(build).glob("*/pytest.xml"))
    for f in files:
        root = ET.parse(f).getroot()
        for suite in root.iter("testsuite"):
            tests += int(suite.get("tests", 0))
            failures += int(suite.get("failures", 0))
            errors += int(suite.get("errors", 0))
            skipped += int(suite.get("skipped", 0))
    passed = tests - failures - errors - skipped
    failed = failures + errors
    print(f"Summary: {passed} passed, {failed} failed, {skipped} skipped")
    if not files:
        print("no test results found under", build, file=sys.stderr)
        return 1
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "build"))
