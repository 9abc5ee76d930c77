#!/usr/bin/env bash
# Runs a command inside a private network namespace that has only loopback
# (with multicast, which DDS discovery needs), so DDS traffic can never
# leave this machine: for trying the node and the latency test by hand.
# Needs root (or unprivileged user namespaces: `unshare --user --map-root-user`).
# Usage: bash scripts/netns.sh COMMAND [ARGS...]
#   e.g. bash scripts/netns.sh target/release/frog-ros latency --rate max
set -euo pipefail
if (( $# == 0 )); then
    echo "usage: bash scripts/netns.sh COMMAND [ARGS...]" >&2
    exit 2
fi
exec unshare --net bash -c '
    ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo || exit 1
    # RUST_LOG is left to the caller: frog-ros keeps rustdds quiet itself,
    # and a RUST_LOG set here would override -v.
    export ROS_DISTRO="${ROS_DISTRO:-jazzy}"
    exec "$@"' netns "$@"
