#!/bin/sh
# Run the test suite in three concurrent lanes, each in its own private network namespace:
#
#   sitl     the real-autopilot flights (tests marked `sitl`, see conftest.py), nice 0
#   ros      the other tests that run nodes or MAVLink peers in real time (marked `ros`),
#            nice 10: the autopilot SITLs and their tracker come first (their tests judge
#            tracking errors in real time; a loaded CPU showed in them)
#   compute  everything else (pure computation), at the lowest CPU priority (nice 19)
#
# Most of the suite's wall time is real-time flying, which leaves the CPU idle; the lanes fill
# it without taking CPU from the real-time processes (a lower lane only gets what the higher
# ones leave). The lanes run concurrently only where every lane gets a network namespace of its own
# (tests/in_private_netns.sh), so that their MAVLink ports and DDS traffic cannot meet;
# elsewhere, or with FTOP_TEST_LANES=1, one pytest runs everything in turn.
#
#   tests/run_lanes.sh PYTHON [PYTEST ARGS...]
#
# The sitl lane's output streams; the other two are printed when they end. Exit status: the
# first failing lane's (a lane that selects no test counts as passed).
set -u
[ "$#" -ge 1 ] || { echo "usage: $0 PYTHON [PYTEST ARGS...]" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
python=$1
shift

if [ "${FTOP_TEST_LANES:-3}" = 1 ] || ! "$here/in_private_netns.sh" --available; then
    exec "$here/in_private_netns.sh" "$python" -m pytest "$@"
fi

# every lane isolates itself, even when this script already runs in a namespace of its own
unset FTOP_IN_NETNS
scratch=$(mktemp -d "${TMPDIR:-/tmp}/ftop-lanes.XXXXXX")
trap 'rm -rf "$scratch"' EXIT
lane() {  # name, marker expression, nice level, then pytest arguments
    name=$1 expression=$2 niceness=$3
    shift 3
    nice -n "$niceness" "$here/in_private_netns.sh" "$python" -m pytest -m "$expression" \
        --basetemp "$scratch/$name" "$@"
    code=$?
    [ "$code" = 5 ] && code=0  # no test selected in this lane
    echo "$code" >"$scratch/$name.code"
}

started=$(date +%s)
lane ros "ros and not sitl" 10 "$@" >"$scratch/ros.log" 2>&1 &
ros=$!
lane compute "not ros and not sitl" 19 "$@" >"$scratch/compute.log" 2>&1 &
compute=$!
echo "-- lane sitl (real autopilots; lanes ros and compute run alongside, printed at their end)"
lane sitl "sitl" 0 "$@"
wait "$ros" "$compute"
status=0
for name in sitl ros compute; do
    if [ "$name" != sitl ]; then
        echo "-- lane $name"
        cat "$scratch/$name.log"
    fi
    code=$(cat "$scratch/$name.code" 2>/dev/null || echo 1)
    [ "$code" != 0 ] && [ "$status" = 0 ] && status=$code
    echo "-- lane $name: exit $code"
done
echo "-- all lanes: $(( $(date +%s) - started )) s, exit $status"
exit "$status"
