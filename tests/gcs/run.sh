#!/usr/bin/env bash
# The ground-station clients users run — MAVProxy, a pymavlink script and a
# MAVSDK script, installed from PyPI at the versions in requirements.txt —
# each connects to `eecpp sim`, sees position, battery and home, uploads one
# of our missions (.waypoints or .plan), arms, flies it and sees it finish.
#
#   tests/gcs/run.sh EECPP_BINARY            # against `eecpp sim`
#   tests/gcs/run.sh EECPP_BINARY --sitl DIR # the same clients against ArduCopter SITL (DIR/start.sh)
#
# The virtualenv is kept in target/gcs-venv (about 20 s to build, 350 MB).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
eecpp=$(cd "$(dirname "${1:?usage: run.sh EECPP_BINARY [--sitl DIR]}")" && pwd)/$(basename "$1")
sitl=""
if [ "${2:-}" = "--sitl" ]; then
    sitl=$(cd "${3:?--sitl needs the SITL directory}" && pwd)
fi

venv="$root/target/gcs-venv"
if ! "$venv/bin/python" -c "import pymavlink, mavsdk, MAVProxy" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q -r "$here/requirements.txt"
    # MAVProxy without its map, 3-D and plotting extras (vtk, opencv, matplotlib: 1 GB).
    "$venv/bin/pip" install -q --no-deps "$(grep -v '^#' "$here/mavproxy.txt")"
fi
py="$venv/bin/python"

work=$(mktemp -d)
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    rm -rf "$work"
}
trap cleanup EXIT

# One of our missions: the 3×6 example placed at the simulated home.
home_lat=43.00075499 home_lon=-78.78893868
"$eecpp" plan --map "$root/config/examples/rect3x6.txt" --origin "43.0008,-78.7890" \
    --home-amsl 180 --out "$work/plan" >/dev/null
grep -q "^0	1	0	16	0	0	0	0	$home_lat	$home_lon	180	1" "$work/plan/drone-1.waypoints" || {
    echo "the example mission's home moved; update run.sh" >&2
    exit 1
}

# An autopilot for one client: the simulator, or SITL (instances 40..42).
port=5900
instance=40
start_autopilot() {
    if [ -z "$sitl" ]; then
        port=$((port + 1))
        "$eecpp" sim --port "$port" --time-scale 5 --home "$home_lat,$home_lon" --seconds 400 \
            >"$work/sim-$port.log" 2>&1 &
        pids+=($!)
        # It listens at once; give it a moment to bind.
        for _ in $(seq 50); do
            if grep -q listening "$work/sim-$port.log" 2>/dev/null; then break; fi
            sleep 0.1
        done
    else
        instance=$((instance + 1))
        port=$((5760 + 10 * instance))
        pids+=("$("$sitl/start.sh" "$work/sitl-$instance" "$instance" 5 "$home_lat,$home_lon,180,0")")
    fi
}

failed=0
run_client() {
    local name=$1
    shift
    echo "== $name against ${sitl:+SITL }${sitl:-eecpp sim} on port $port"
    if ! timeout 400 "$@"; then
        echo "== $name FAILED"
        failed=1
    fi
    kill "${pids[-1]}" 2>/dev/null || true
}

start_autopilot
run_client pymavlink "$py" "$here/pymavlink_fly.py" "tcp:127.0.0.1:$port" "$work/plan/drone-1.waypoints"
start_autopilot
run_client mavsdk "$py" "$here/mavsdk_fly.py" "tcpout://127.0.0.1:$port" "$work/plan/drone-1.plan"
start_autopilot
mkdir -p "$work/mavproxy"
run_client mavproxy "$py" "$here/mavproxy_fly.py" "$venv/bin/mavproxy.py" "tcp:127.0.0.1:$port" \
    "$work/plan/drone-1.waypoints" "$work/mavproxy"
exit $failed
