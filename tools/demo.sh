#!/usr/bin/env bash
# The main job (README's first command: `make demo`, which runs DEMO_CMD = tools/demo.sh).
#
#   tools/demo.sh [mrig-sim demo options, e.g. --ideal, --set NAME=VALUE, --duration S]
#
# 1. writes the batch bag of the demo profile (steps through zero and both signs, 20 s),
# 2. starts the ROS node `mrig_gyro` (rate_input.source: profile, recording enabled) inside a
#    loopback-only network namespace, lets it run for 20 s, stops it with SIGINT,
# 3. runs `mrig-sim analyze` on the node's bag: prints the table and the plot file names,
# 4. compares the node bag with the batch bag (statistical rule of `mrig-sim compare`).
# Output: ./mrig_demo/ (bags node_bag*, batch_bag*, plots/); MRIG_DEMO_OUT=DIR changes it.
# Outside a network namespace the script re-executes itself through tools/netns_run.sh.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${VENV:-$ROOT/.venv}
case "$VENV" in /*) ;; *) VENV=$ROOT/$VENV ;; esac

if [ "${MRIG_SIM_NETNS:-}" != "1" ]; then
    exec "$ROOT/tools/netns_run.sh" "${BASH_SOURCE[0]}" "$@"
fi
if [ ! -x "$VENV/bin/mrig-sim" ]; then
    echo "demo: no $VENV/bin/mrig-sim; run 'make setup' first" >&2
    exit 1
fi
exec "$VENV/bin/mrig-sim" demo --node --out "${MRIG_DEMO_OUT:-mrig_demo}" "$@"
