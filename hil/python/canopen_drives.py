#!/usr/bin/env python3
"""CiA 402 drives on python-canopen: a CANopen stack that is not gpmp's, to run gpmp's master
against.

Each node is a `canopen.LocalNode` whose object dictionary is loaded from gpmp's EDS
(`adapter/robots/gpmp_cia402_drive.eds`): python-canopen's SDO server answers the master's
writes and read-backs (and refuses what the EDS does not declare, or declares with another
size), its NMT slave follows NMT commands and produces the heartbeat 0x1017 asks for. What
python-canopen leaves to the application is written here from the standards, not from gpmp's
code:

- the CiA 402 state machine (CiA 402-2 figure 10, table 4): the controlword of RPDO1 (0x200 +
  node) is acted on at each SYNC; a command that is no transition from the present state is
  refused (the drive stays, and the refusal is recorded); a fault is left on the rising edge
  of bit 7 only; quick stop ends in switch on disabled under 0x605A 0-4, stays under 5-8;
- TPDO1 (0x180 + node) on each SYNC while NMT operational: the statusword with the bits
  CiA 402 gives each state (and no others) and the position, targets held to 0x607D;
- the consumer heartbeat of 0x1016:01 (watched from the first heartbeat heard): when it stops,
  EMCY 0x8130, the reaction 0x6007 asks for (1 fault, 2 disable voltage, 3 quick stop) and the
  NMT state 0x1029:01 asks for (0 pre-operational, 2 stopped).

Runs until SIGTERM or --seconds, then writes a JSON report: how late the SYNCs were acted on
(the interpreter's own lag), and per node the refusals, the states it went through, the
objects the master wrote (as the SDO server stored them), the losses of the master's heartbeat
(and how long after its last), its last state.
"""

import argparse
import fcntl
import json
import signal
import socket
import struct
import threading
import time

import canopen

# Statusword patterns of CiA 402-2 table 30 (bits 0-3, 5, 6), nothing else set.
STATUS = {
    "not_ready": 0x0000,
    "switch_on_disabled": 0x0040,
    "ready_to_switch_on": 0x0021,
    "switched_on": 0x0023,
    "operation_enabled": 0x0027,
    "quick_stop_active": 0x0007,
    "fault_reaction_active": 0x000F,
    "fault": 0x0008,
}


def command(cw):
    """The command of a controlword's bits 0-3 (CiA 402-2 table 4)."""
    b = cw & 0x0F
    if b & 0b0010 == 0:
        return "disable_voltage"  # x x 0 x
    if b & 0b0100 == 0:
        return "quick_stop"  # x 0 1 x
    if b & 0b0001 == 0:
        return "shutdown"  # x 1 1 0
    if b & 0b1000 == 0:
        return "switch_on"  # 0 1 1 1 (also disable operation)
    return "enable_operation"  # 1 1 1 1


# (state, command) -> next state, as figure 10 numbers the transitions. Anything absent is no
# transition: refused.
TABLE = {
    ("switch_on_disabled", "shutdown"): "ready_to_switch_on",  # 2
    ("switch_on_disabled", "disable_voltage"): "switch_on_disabled",
    ("switch_on_disabled", "quick_stop"): "switch_on_disabled",
    ("ready_to_switch_on", "switch_on"): "switched_on",  # 3
    ("ready_to_switch_on", "enable_operation"): "operation_enabled",  # 3 + 4
    ("ready_to_switch_on", "shutdown"): "ready_to_switch_on",
    ("ready_to_switch_on", "disable_voltage"): "switch_on_disabled",  # 7
    ("ready_to_switch_on", "quick_stop"): "switch_on_disabled",  # 7
    ("switched_on", "enable_operation"): "operation_enabled",  # 4
    ("switched_on", "switch_on"): "switched_on",
    ("switched_on", "shutdown"): "ready_to_switch_on",  # 6
    ("switched_on", "disable_voltage"): "switch_on_disabled",  # 10
    ("switched_on", "quick_stop"): "switch_on_disabled",  # 10
    ("operation_enabled", "switch_on"): "switched_on",  # 5
    ("operation_enabled", "shutdown"): "ready_to_switch_on",  # 8
    ("operation_enabled", "disable_voltage"): "switch_on_disabled",  # 9
    ("operation_enabled", "quick_stop"): "quick_stop_active",  # 11
    ("operation_enabled", "enable_operation"): "operation_enabled",
    ("quick_stop_active", "disable_voltage"): "switch_on_disabled",  # 12
    ("quick_stop_active", "quick_stop"): "quick_stop_active",
}


# struct can_frame of linux/can.h: identifier, length, 3 bytes of padding, 8 data bytes.
FRAME = struct.Struct("=IB3x8s")
SIOCGSTAMP = 0x8906  # the last frame's arrival time, as a struct timeval


class Cyclic:
    """The cyclic traffic on a raw CAN socket of its own, read in the main thread: SYNC, each
    node's RPDO1, the master's heartbeat in; TPDO1 out. python-canopen's bus carries NMT and
    SDO only, so that the cyclic frames do not wait behind its listener thread."""

    def __init__(self, channel, ids, poll_s):
        self.sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        wanted = b"".join(struct.pack("=II", i, 0x7FF) for i in ids)
        self.sock.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, wanted)
        self.sock.bind((channel,))
        self.sock.settimeout(poll_s)

    def recv(self):
        """(identifier, data, arrival as time.time()) of the next frame, None after the poll time."""
        try:
            frame = self.sock.recv(FRAME.size)
        except socket.timeout:
            return None
        can_id, length, data = FRAME.unpack(frame)
        sec, usec = struct.unpack("@ll", fcntl.ioctl(self.sock, SIOCGSTAMP, struct.pack("@ll", 0, 0)))
        return can_id & socket.CAN_SFF_MASK, data[:length], sec + usec * 1e-6

    def send(self, can_id, data):
        self.sock.send(FRAME.pack(can_id, len(data), bytes(data)))


class Drive:
    def __init__(self, network, cyclic, node_id, eds, master_node):
        self.node = canopen.LocalNode(node_id, eds)
        network.add_node(self.node)
        self.cyclic = cyclic
        self.id = node_id
        self.master_node = master_node
        self.state = "switch_on_disabled"
        self.control = 0
        self.applied = 0
        self.target = 0
        self.position = 0
        self.refused = []
        self.visited = ["switch_on_disabled"]
        self.master_heard = None
        self.losses = []
        # The objects read on every SYNC and poll, as last written: kept by the write callback
        # (which runs just before the SDO server stores them), so that reading them does not
        # take the interpreter from the SDO server under emulation.
        self.written = {}
        self.node.add_write_callback(self.on_write)
        # Boot: reset (boot-up message), then pre-operational (starts the heartbeat of 0x1017).
        self.node.nmt.send_command(0x81)
        self.node.nmt.send_command(0x80)

    def on_write(self, index, subindex, od, data):
        self.written[(index, subindex)] = bytes(data)

    def value(self, index, sub, fmt):
        """An object's value as last written, else as the dictionary gives it."""
        data = self.written.get((index, sub))
        if data is None:
            try:
                data = self.node.get_data(index, sub)
            except canopen.SdoAbortedError:
                return None
            # A write since get_data has already put the newer value here.
            data = self.written.setdefault((index, sub), data)
        return struct.unpack_from(fmt, data)[0]

    def on_rpdo(self, data):
        if len(data) != 6 or self.node.nmt.state != "OPERATIONAL":
            return
        cw, target = struct.unpack_from("<Hi", data)
        self.control, self.target = cw, target

    def on_master_heartbeat(self):
        self.master_heard = time.monotonic()

    def go(self, state):
        self.state = state
        if self.visited[-1] != state:
            self.visited.append(state)

    def on_sync(self):
        cw, previous = self.control, self.applied
        self.applied = cw
        if self.node.nmt.state != "OPERATIONAL":
            return
        option = self.value(0x605A, 0, "<h")
        stays = option is not None and 5 <= option <= 8
        if self.state == "fault":
            if cw & 0x80 and not previous & 0x80:
                self.go("switch_on_disabled")  # 15
        else:
            nxt = TABLE.get((self.state, command(cw)))
            if self.state == "quick_stop_active" and command(cw) == "enable_operation" and stays:
                nxt = "operation_enabled"  # 16
            if nxt is None:
                if not self.refused or self.refused[-1][1:] != [self.state, cw]:
                    self.refused.append([time.monotonic(), self.state, cw])
            else:
                self.go(nxt)
        if self.state == "quick_stop_active" and not stays:
            # Stopped at once (these drives have no inertia): transition 12.
            self.go("switch_on_disabled")
        if self.state == "operation_enabled":
            lo = self.value(0x607D, 1, "<i")
            hi = self.value(0x607D, 2, "<i")
            self.position = min(max(self.target, lo), hi)
        status = STATUS[self.state]
        position = self.position
        self.cyclic.send(0x180 + self.id, struct.pack("<Hi", status, position))

    def watch(self):
        """The consumer heartbeat (0x1016:01): acted on once per silence."""
        consumer = self.value(0x1016, 1, "<I") or 0
        node, ms = (consumer >> 16) & 0x7F, consumer & 0xFFFF
        if node == 0 or ms == 0:
            return
        heard = self.master_heard
        if heard is None or time.monotonic() - heard <= ms / 1000.0:
            return
        self.master_heard = None
        self.losses.append([time.monotonic(), (time.monotonic() - heard) * 1e3])
        reaction = self.value(0x6007, 0, "<h")
        if reaction == 1:
            self.go("fault")
        elif reaction == 2:
            self.go("switch_on_disabled")
        elif reaction == 3:
            nxt = TABLE.get((self.state, "quick_stop"), self.state)
            self.go(nxt)
            self.control = self.applied = 0x0002
            option = self.value(0x605A, 0, "<h")
            if nxt == "quick_stop_active" and not (option is not None and 5 <= option <= 8):
                # Stopped at once, no SYNC needed: transition 12.
                self.go("switch_on_disabled")
        behaviour = self.value(0x1029, 1, "<B")
        self.node.emcy.send(0x8130, 0x10)
        if behaviour == 0 and self.node.nmt.state == "OPERATIONAL":
            self.node.nmt.send_command(0x80)
        elif behaviour == 2:
            self.node.nmt.send_command(0x02)

    def stored(self, index, sub, fmt):
        """An object's value as the SDO server holds it."""
        try:
            return struct.unpack_from(fmt, self.node.get_data(index, sub))[0]
        except canopen.SdoAbortedError:
            return None

    def report(self):
        objects = {}
        for index, sub, fmt in [
            (0x6060, 0, "<b"),
            (0x1017, 0, "<H"),
            (0x60C2, 1, "<B"),
            (0x60C2, 2, "<b"),
            (0x1016, 1, "<I"),
            (0x6007, 0, "<h"),
            (0x1029, 1, "<B"),
            (0x605A, 0, "<h"),
            (0x6085, 0, "<I"),
            (0x6065, 0, "<I"),
            (0x6066, 0, "<H"),
            (0x607D, 1, "<i"),
            (0x607D, 2, "<i"),
        ]:
            objects[f"{index:04X}:{sub:02X}"] = self.stored(index, sub, fmt)
        return {
            "node": self.id,
            "state": self.state,
            "nmt": self.node.nmt.state,
            "visited": self.visited,
            "refused": self.refused,
            "objects": objects,
            "master_losses_after_ms": [after for _, after in self.losses],
            "stored": sorted(f"{i:04X}:{s:02X}" for i in self.node.data_store for s in self.node.data_store[i]),
        }


def quantiles(seconds):
    """Median, 99th percentile and largest of a list of delays, in ms."""
    if not seconds:
        return None
    v = sorted(seconds)
    at = lambda q: v[min(len(v) - 1, int(q * len(v)))] * 1e3
    return {"n": len(v), "p50": at(0.5), "p99": at(0.99), "max": v[-1] * 1e3}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("--eds", required=True)
    ap.add_argument("--nodes", default="1,2,3,4,5,6,7")
    ap.add_argument("--master-node", type=int, default=127)
    ap.add_argument("--report", required=True)
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--poll-ms", type=float, default=2.0, help="how often the consumer heartbeat is checked")
    a = ap.parse_args()
    nodes = [int(n) for n in a.nodes.split(",")]
    heartbeat = 0x700 + a.master_node
    # The controllers' acceptance filters, as a drive's: python-canopen hears NMT and each
    # node's SDO requests, the cyclic socket SYNC, each node's RPDO1 and the master's heartbeat.
    # The other drives' heartbeats and TPDOs reach neither.
    network = canopen.Network()
    network.connect(
        interface="socketcan",
        channel=a.channel,
        can_filters=[{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in [0x000] + [0x600 + n for n in nodes]],
    )
    cyclic = Cyclic(a.channel, [0x080, heartbeat] + [0x200 + n for n in nodes], a.poll_ms / 1000.0)
    drives = {n: Drive(network, cyclic, n, a.eds, a.master_node) for n in nodes}
    late = []  # how long after its arrival each SYNC was acted on (s)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    print(f"canopen drives {a.nodes} on {a.channel} (python-canopen {canopen.__version__})", flush=True)
    t0 = watched = time.monotonic()
    while not done.is_set() and time.monotonic() - t0 < a.seconds:
        frame = cyclic.recv()
        if frame is not None:
            can_id, data, arrived = frame
            if can_id == 0x080:
                late.append(time.time() - arrived)
                for d in drives.values():
                    d.on_sync()
            elif can_id == heartbeat:
                for d in drives.values():
                    d.on_master_heartbeat()
            elif can_id - 0x200 in drives:
                drives[can_id - 0x200].on_rpdo(data)
        now = time.monotonic()
        if frame is None or now - watched >= a.poll_ms / 1000.0:
            watched = now
            for d in drives.values():
                d.watch()
    with open(a.report, "w") as f:
        json.dump(
            {"canopen": canopen.__version__, "sync_late_ms": quantiles(late), "drives": [d.report() for d in drives.values()]},
            f,
            indent=1,
        )
    network.disconnect()


if __name__ == "__main__":
    main()
