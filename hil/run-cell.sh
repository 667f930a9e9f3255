#!/usr/bin/env bash
# hil/run-cell.sh [gpmp-hil cell OPTIONS]
#
# The whole loop on a real CAN bus and real shared memory: `gpmp-hil drives` (simulated
# CiA 402 drives + the world), `gpmp-hil camera` (rendered frames over iceoryx2), `candump -L`
# recording the bus and the adapter `gpmp run` driving them over vcan0 — showing the adapter's
# progress, ending with the bus checked against CiA 402 and the timing (see
# `gpmp-hil cell --help`; outputs in target/hil/cell unless --out). Builds the release
# binaries first. Where the kernel has no vcan it runs itself inside hil/vm/gpmp-vm (qemu,
# TCG: about 20× slower, so the run allows older frames and renders at 2 Hz; the figures it
# reports are marked emulated).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/.." && pwd)
cd "$repo"
if [ -z "${GPMP_IN_VM:-}" ]; then
    cargo build --release -p gpmp-adapter -p gpmp-hil --bins
fi
if ! ip link show vcan0 >/dev/null 2>&1; then
    if ip link add dev vcan0 type vcan 2>/dev/null && ip link set up vcan0; then
        :
    elif [ -z "${GPMP_IN_VM:-}" ]; then
        echo "run-cell: this kernel has no vcan; running in the CAN VM (hil/vm/gpmp-vm)" >&2
        GPMP_IN_VM=1 exec "$here/vm/gpmp-vm" -- "$0" "$@"
    else
        echo "run-cell: no vcan0 even in the VM" >&2
        exit 1
    fi
fi
exec target/release/gpmp-hil cell "$@"
