#!/usr/bin/env bash
# Runs every package's tests with colcon, then prints one closing line
# ("Summary: N passed, M failed, K skipped") and exits non-zero on any failure.
# The run happens in a private network namespace with only loopback when the
# machine allows it (root), so no DDS packet can leave the machine.
set -o pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
rm -rf build/*/pytest.xml build/*/test_results log/latest_test 2>/dev/null
cmd=(colcon test --base-paths src tests --executor sequential
     --event-handlers console_direct+ "$@")
if [ "$(id -u)" = 0 ] && unshare -n true 2>/dev/null; then
  unshare -n bash -c 'ip link set lo up && exec "$@"' _ "${cmd[@]}"
else
  "${cmd[@]}"
fi
rc=$?
python scripts/test_summary.py build
sum=$?
[ $rc -eq 0 ] && [ $sum -eq 0 ]
