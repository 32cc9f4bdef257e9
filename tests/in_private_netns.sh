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
#   tests/in_private_netns.sh --available             # exit 0 if a namespace can be made here
#   FTOP_NO_NETNS=1 tests/in_private_netns.sh ...     # never isolate
set -eu
[ "$#" -ge 1 ] || { echo "usage: $0 COMMAND [ARGS...] | --available" >&2; exit 2; }
isolation=no
if [ "${FTOP_NO_NETNS:-0}" != 1 ] && command -v unshare >/dev/null && command -v ip >/dev/null
then
    if [ "$(id -u)" = 0 ]; then flags=-n; else flags=-rn; fi
    if unshare $flags true 2>/dev/null; then isolation=yes; fi
fi
if [ "$1" = --available ]; then
    [ "$isolation" = yes ]
    exit
fi
if [ "$isolation" = yes ] && [ -z "${FTOP_IN_NETNS:-}" ]; then
    export FTOP_IN_NETNS=1
    exec unshare $flags sh -c 'ip link set lo up && exec "$@"' sh "$@"
fi
exec "$@"
