#!/usr/bin/env bash
# A three-host test bed on one machine: network namespaces joined by veth pairs to a software switch.
#
#   bash scripts/netns.sh up   [TAG]   create <TAG>b (10.77.0.1, the bridge), <TAG>c (10.77.0.2, the
#                                      controller), <TAG>e (10.77.0.3, the estimator), and the switch
#                                      namespace <TAG>s holding the Linux bridge all three are plugged into
#   bash scripts/netns.sh down [TAG]   remove them
#   bash scripts/netns.sh demo [TAG]   up, fly a 5 s spiral with bridge, controller and estimator in the
#                                      three namespaces over TCP, compare with the in-process run, down
#
# TAG defaults to "pida" and must be at most 8 characters (interface names have 15). Needs root and
# iproute2. Each process then runs with `ip netns exec <TAG>x ...` and talks to 10.77.0.1:7447.
set -euo pipefail
cmd="${1:-demo}"
tag="${2:-pida}"
[ "${#tag}" -le 8 ] || { echo "netns: TAG must be at most 8 characters" >&2; exit 2; }
sw="${tag}s"

up() {
    ip netns add "$sw"
    ip -n "$sw" link add br0 type bridge
    ip -n "$sw" link set br0 up
    ip -n "$sw" link set lo up
    local i=1
    for role in b c e; do
        local ns="${tag}${role}"
        ip netns add "$ns"
        ip link add "v${tag}${role}" type veth peer name "p${tag}${role}"
        ip link set "v${tag}${role}" netns "$ns"
        ip link set "p${tag}${role}" netns "$sw"
        ip -n "$sw" link set "p${tag}${role}" master br0 up
        ip -n "$ns" link set lo up
        ip -n "$ns" addr add "10.77.0.${i}/24" dev "v${tag}${role}"
        ip -n "$ns" link set "v${tag}${role}" up
        i=$((i + 1))
    done
}

down() {
    for ns in "${tag}b" "${tag}c" "${tag}e" "$sw"; do
        ip netns del "$ns" 2>/dev/null || true
    done
}

case "$cmd" in
up) up ;;
down) down ;;
demo)
    cd "$(dirname "$0")/.."
    pida=target/release/pida
    [ -x "$pida" ] || cargo build --release -p fmu -p component-fmu -p pida
    trap down EXIT
    down
    up
    out="$(mktemp -d)"
    sed 's/^duration = .*/duration = 5.0/' scenarios/spiral.toml > "$out/spiral.toml"
    ep=tcp/10.77.0.1:7447
    ip netns exec "${tag}b" "$pida" bridge "$out/spiral.toml" --run-id netns --listen "$ep" --out "$out/netns" &
    b=$!
    ip netns exec "${tag}c" "$pida" peer controller --run-id netns --connect "$ep" &
    c=$!
    ip netns exec "${tag}e" "$pida" peer estimator --run-id netns --connect "$ep" &
    e=$!
    wait "$b" "$c" "$e"
    "$pida" fly "$out/spiral.toml" --transport in-process --out "$out/direct" > /dev/null
    if cmp "$out/netns/spiral.csv" "$out/direct/spiral.csv"; then
        echo "netns: the three-namespace run is byte-identical to the in-process run ($out)"
    else
        echo "netns: the runs differ ($out)" >&2
        exit 1
    fi
    ;;
*)
    echo "usage: $0 up|down|demo [TAG]" >&2
    exit 2
    ;;
esac
