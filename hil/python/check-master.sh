#!/usr/bin/env bash
# check-master.sh OUT [--emulated] [CONFIG]
#
# gpmp's CANopen master against drives built on python-canopen (hil/python/canopen_drives.py),
# on vcan0 (run it in hil/vm/gpmp-vm where the kernel has no CAN): the drives start, then
# `gpmp-hil master-check` sets them up, enables them, moves every axis and ends the run (quick
# stop, disable); a second master-check does the same and then stops as a killed adapter
# would. The drives' report (OUT/drives.json) and each check's (OUT/first.json,
# OUT/abandoned.json) are left for the test to read. --emulated: the timeouts of an emulated
# machine (`gpmp-hil master-check --emulated`). Python: GPMP_PYTHON (with canopen and
# python-can), else python3.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
out=${1:?usage: check-master.sh OUT [--emulated] [CONFIG]}
shift
emulated=()
# The drives' main loop waits for a cyclic frame at most this long before it checks the
# master's heartbeat: 2 ms natively; 10 ms emulated, so that the loop leaves python-canopen's
# SDO server (the same interpreter) the time it needs.
poll_ms=2
if [ "${1:-}" = "--emulated" ]; then
    emulated=(--emulated)
    poll_ms=10
    shift
fi
config=${1:-$repo/adapter/robot.toml}
python=${GPMP_PYTHON:-python3}
hil=$repo/target/release/gpmp-hil
mkdir -p "$out"
ip link show vcan0 >/dev/null 2>&1 || { ip link add dev vcan0 type vcan && ip link set up vcan0; }
"$python" "$here/canopen_drives.py" --channel vcan0 \
    --eds "$repo/adapter/robots/gpmp_cia402_drive.eds" --report "$out/drives.json" \
    --poll-ms "$poll_ms" >"$out/drives.log" 2>&1 &
drives=$!
trap 'kill $drives 2>/dev/null || true' EXIT
# The drives print their line once every node is on the bus (the interpreter's start takes
# seconds, more in the VM on a cold cache); the master starts after that, not after a guess.
for _ in $(seq 1200); do
    grep -q '^canopen drives ' "$out/drives.log" && break
    kill -0 $drives 2>/dev/null || break
    sleep 0.1
done
if ! grep -q '^canopen drives ' "$out/drives.log"; then
    echo "check-master: the python-canopen drives did not start within 120 s:" >&2
    cat "$out/drives.log" >&2
    exit 1
fi
"$hil" master-check --config "$config" --can vcan0 --out "$out/first.json" "${emulated[@]}"
sleep 1
"$hil" master-check --config "$config" --can vcan0 --out "$out/abandoned.json" --abandon "${emulated[@]}"
# Long enough for the drives to notice the master gone (their consumer time, 100 ms).
sleep 2
kill -TERM $drives
wait $drives || true
trap - EXIT
echo "check-master: reports in $out"
