#!/usr/bin/env bash
# hil/run-cell.sh [--actions N] [--timeout S]
#
# The whole loop on a real CAN bus: `gpmp-hil drives` (simulated CiA 402 drives + the world)
# and `gpmp-hil camera` (rendered frames over iceoryx2) stand in for the robot, `gpmp run`
# drives them over vcan0, `candump -l` records the bus. Where the kernel has no vcan it runs
# itself inside hil/vm/gpmp-vm. Writes target/hil/: the config used, the adapter's log, the
# world report (true objects, grasps, collisions) and the candump log.
#
# Under the VM's emulation (TCG, ~20× slower) frames take seconds to render, so the config
# allows frames up to 15 s old and the camera renders at 2 Hz; on a native kernel use 500 ms
# and 30 Hz (the reference robot.toml).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/.." && pwd)
actions=30
limit=900
while [ $# -gt 0 ]; do
    case "$1" in
        --actions) actions=$2; shift 2 ;;
        --timeout) limit=$2; shift 2 ;;
        *) echo "usage: hil/run-cell.sh [--actions N] [--timeout S]" >&2; exit 2 ;;
    esac
done
cd "$repo"
out=target/hil
mkdir -p "$out"
if ! ip link show vcan0 >/dev/null 2>&1; then
    if ip link add dev vcan0 type vcan 2>/dev/null && ip link set up vcan0; then
        :
    elif [ -z "${GPMP_IN_VM:-}" ]; then
        cargo build --release -p gpmp-adapter -p gpmp-hil
        GPMP_IN_VM=1 exec "$here/vm/gpmp-vm" -- "$0" --actions "$actions" --timeout "$limit"
    else
        echo "run-cell: no vcan0 even in the VM" >&2
        exit 1
    fi
fi
bin=target/release
[ -x "$bin/gpmp" ] && [ -x "$bin/gpmp-hil" ] || cargo build --release -p gpmp-adapter -p gpmp-hil
cfg=$out/robot.toml
age=500; rate=30
if [ -n "${GPMP_IN_VM:-}" ]; then age=15000; rate=2; fi
sed -e 's/^interface = "can0"/interface = "vcan0"/' \
    -e "s|\"robots/|\"$repo/adapter/robots/|" \
    -e "s|^checkpoint = .*|checkpoint = \"/tmp/gpmp-cell-state\"|" \
    -e "s/^max_age_ms = .*/max_age_ms = $age/" \
    -e "s/^max_actions = .*/max_actions = $actions/" \
    adapter/robot.toml > "$cfg"
rm -f "$out"/candump-*.log "$out/world.json"
(cd "$out" && exec candump -l vcan0) >/dev/null 2>&1 &
dump=$!
"$bin/gpmp-hil" drives --config "$cfg" --report "$out/world.json" > "$out/drives.log" 2>&1 &
drives=$!
"$bin/gpmp-hil" camera --config "$cfg" --rate "$rate" > "$out/camera.log" 2>&1 &
camera=$!
set +e
timeout --signal=TERM "$limit" "$bin/gpmp" run --config "$cfg" --fresh 2>&1 | tee "$out/adapter.log"
rc=${PIPESTATUS[0]}
set -e
kill -TERM "$camera" "$drives" 2>/dev/null || true
wait "$camera" "$drives" 2>/dev/null || true
kill -TERM "$dump" 2>/dev/null || true
wait "$dump" 2>/dev/null || true
echo "--- drives"; cat "$out/drives.log"
echo "--- camera"; cat "$out/camera.log"
echo "--- world"; grep -E '"(grasps|collisions|first_collision|garbage_sent)"' "$out/world.json" || true
ls -l "$out"/candump-*.log 2>/dev/null || true
exit "$rc"
