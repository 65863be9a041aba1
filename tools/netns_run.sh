#!/usr/bin/env bash
# Run one command in a fresh network namespace that has only loopback (DESIGN.md section 4).
#
#   tools/netns_run.sh CMD [ARGS...]
#
# DDS discovery multicasts on every interface, so every process that may call rclpy.init()
# (tests, the demo, benchmarks) goes through this script:
#   unshare --net sh -c 'ip link set lo up && exec CMD'
# with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. As root a plain `unshare --net` is used;
# otherwise an unprivileged user namespace (`unshare --user --map-root-user --net`) if the
# kernel allows it. Inside, it checks that loopback is the only link, then exports
# MRIG_SIM_NETNS=1 (ROS tests may refuse to run without it) and execs CMD.
# Exit status: CMD's own, or 97 when the namespace could not be set up.
# Also points the ament index at the venv (AMENT_PREFIX_PATH=$VENV) so ament_index_python
# finds the message packages installed from the ros-jazzy-* wheels.
set -euo pipefail

if [ "$#" -lt 1 ]; then
    echo "usage: $0 CMD [ARGS...]" >&2
    exit 2
fi

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=${VENV:-$ROOT/.venv}
case "$VENV" in /*) ;; *) VENV=$ROOT/$VENV ;; esac

die() { echo "netns_run: $*" >&2; exit 97; }

command -v unshare >/dev/null 2>&1 || die "'unshare' not found (Debian: apt-get install util-linux)"
command -v ip >/dev/null 2>&1 || die "'ip' not found (Debian: apt-get install iproute2)"

# Pick a way to get a private network namespace, and say why when there is none.
if err_root=$(unshare --net true 2>&1); then
    UNSHARE=(unshare --net)
elif err_user=$(unshare --user --map-root-user --net true 2>&1); then
    UNSHARE=(unshare --user --map-root-user --net)
else
    {
        echo "netns_run: cannot create a network namespace, refusing to start ROS processes"
        echo "  unshare --net:                       ${err_root:-failed}"
        echo "  unshare --user --map-root-user --net: ${err_user:-failed}"
        echo "  Run as root (or with CAP_SYS_ADMIN), or enable unprivileged user namespaces"
        echo "  (sysctl kernel.unprivileged_userns_clone=1 / user.max_user_namespaces > 0)."
        echo "  In a container this also needs seccomp/AppArmor to allow unshare(CLONE_NEWNET)."
    } >&2
    exit 97
fi

if [ -d "$VENV" ]; then
    export VIRTUAL_ENV=$VENV
    export PATH="$VENV/bin:$PATH"
    export AMENT_PREFIX_PATH=$VENV
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_STATIC_PEERS ROS_LOCALHOST_ONLY

exec "${UNSHARE[@]}" -- sh -c '
    if ! ip link set lo up; then
        echo "netns_run: could not bring up lo in the new namespace" >&2
        exit 97
    fi
    links=$(ip -o link show | wc -l)
    if [ "$links" -ne 1 ]; then
        echo "netns_run: expected only lo in the namespace, found:" >&2
        ip -o link show >&2
        exit 97
    fi
    export MRIG_SIM_NETNS=1
    exec "$@"
' netns_run "$@"
