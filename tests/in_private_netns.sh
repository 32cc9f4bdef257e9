#!/bin/sh
# Run a command in a private network namespace with only loopback up, where this machine allows
# it (as root, or with unprivileged user namespaces); otherwise run it as it is.
#
# Why: the autopilot SITLs of the tracker tests bind some UDP ports on all interfaces, and two
# test runs on one machine would collide on MAVLink ports and DDS domains. Inside the namespace
# nothing is reachable from outside and every run has the loopback interface to itself. DDS
# discovery works there with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
#
#   tests/in_private_netns.sh COMMAND [ARGS...]
#   FTOP_NO_NETNS=1 tests/in_private_netns.sh ...     # never isolate
set -eu
[ "$#" -ge 1 ] || { echo "usage: $0 COMMAND [ARGS...]" >&2; exit 2; }
if [ "${FTOP_NO_NETNS:-0}" != 1 ] && [ -z "${FTOP_IN_NETNS:-}" ] && command -v unshare >/dev/null \
    && command -v ip >/dev/null; then
    if [ "$(id -u)" = 0 ]; then flags=-n; else flags=-rn; fi
    if unshare $flags true 2>/dev/null; then
        export FTOP_IN_NETNS=1
        exec unshare $flags sh -c 'ip link set lo up && exec "$@"' sh "$@"
    fi
fi
exec "$@"
