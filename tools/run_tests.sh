#!/usr/bin/env bash
# The project's test command (what `make test` runs after `make setup`):
#   1. ruff check . (lint errors fail the run)
#   2. the whole pytest suite, in ONE loopback-only network namespace (tools/netns_run.sh),
#      with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, AMENT_PREFIX_PATH=<venv> and
#      MRIG_SIM_NETNS=1 exported.
# Extra arguments go to pytest:  tools/run_tests.sh -k packaging -x
#
# Tests that start ROS (rclpy.init, node subprocesses) should refuse to run outside the
# namespace, e.g. in their module or fixture:
#     if os.environ.get("MRIG_SIM_NETNS") != "1":
#         pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only netns)")
# pytest's exit code 5 (no tests collected) is a failure here.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
VENV=${VENV:-$ROOT/.venv}
case "$VENV" in /*) ;; *) VENV=$ROOT/$VENV ;; esac
export VENV

if [ ! -x "$VENV/bin/python" ]; then
    echo "run_tests: no virtualenv at $VENV; run 'make setup' first" >&2
    exit 1
fi

start=$SECONDS
echo "run_tests: ruff check ."
if ! "$VENV/bin/ruff" check .; then
    echo "run_tests: FAILED: ruff found lint errors (see above)" >&2
    exit 1
fi

echo "run_tests: pytest in a loopback-only network namespace"
set +e
"$ROOT/tools/netns_run.sh" "$VENV/bin/python" -m pytest "$@"
rc=$?
set -e

case "$rc" in
    0) echo "run_tests: OK ($((SECONDS - start)) s)" ;;
    5) echo "run_tests: FAILED: pytest collected no tests (exit 5); an empty run does not pass" >&2
       rc=1 ;;
    97) echo "run_tests: FAILED: the network namespace was not set up (see above)" >&2
        rc=1 ;;
    *) echo "run_tests: FAILED: pytest exit code $rc ($((SECONDS - start)) s)" >&2 ;;
esac
exit "$rc"
