#!/usr/bin/env python3
"""A depth-camera driver in Python publishing frames to gpmp's adapter over iceoryx2.

The contract (README, "Camera in"): a publish-subscribe service whose payload is a slice of
u16 depth values and whose user header is the 48-byte `gpmp::DepthFrameHeader`. This script
declares the same header with ctypes under the same type name and publishes either raw frames
(little-endian u16, width × height values per frame, from --raw) or a test pattern.

    pip install iceoryx2==0.10.0
    python3 adapter/examples/publish_depth.py --frames 30 --rate 30

The adapter's QoS must be matched when this script creates the service first.
"""

import argparse
import ctypes
import sys
import time

import iceoryx2 as iox2


class DepthFrameHeader(ctypes.Structure):
    """gpmp::DepthFrameHeader, layout version 1 (48 bytes, 8-aligned)."""

    _fields_ = [
        ("frame_id", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("layout_version", ctypes.c_uint32),
        ("width", ctypes.c_uint32),
        ("height", ctypes.c_uint32),
        ("depth_scale", ctypes.c_float),
        ("fx", ctypes.c_float),
        ("fy", ctypes.c_float),
        ("cx", ctypes.c_float),
        ("cy", ctypes.c_float),
    ]

    @staticmethod
    def type_name() -> str:
        return "gpmp::DepthFrameHeader"


assert ctypes.sizeof(DepthFrameHeader) == 48


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--service", default="gpmp/camera/depth")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--fx", type=float, default=570.3)
    p.add_argument("--fy", type=float, default=570.3)
    p.add_argument("--cx", type=float, default=319.5)
    p.add_argument("--cy", type=float, default=239.5)
    p.add_argument("--scale", type=float, default=0.001, help="metres per depth unit")
    p.add_argument("--raw", help="file of little-endian u16 frames")
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--rate", type=float, default=30.0)
    p.add_argument("--wait-subscriber", type=float, default=5.0,
                   help="seconds to wait for a subscriber before publishing")
    a = p.parse_args()
    n = a.width * a.height

    raw = open(a.raw, "rb").read() if a.raw else None
    if raw is not None and len(raw) % (2 * n) != 0:
        print(f"{a.raw}: {len(raw)} bytes is not a whole number of {a.width} x {a.height} frames",
              file=sys.stderr)
        return 1

    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    service = (
        node.service_builder(iox2.ServiceName.new(a.service))
        .publish_subscribe(iox2.Slice[ctypes.c_uint16])
        .user_header(DepthFrameHeader)
        # The adapter's QoS: 2 frames buffered, 4 borrowed, no history, oldest dropped.
        .subscriber_max_buffer_size(2)
        .subscriber_max_borrowed_samples(4)
        .history_size(0)
        .enable_safe_overflow(True)
        .open_or_create()
    )
    publisher = service.publisher_builder().initial_max_slice_len(n).create()
    t0 = time.monotonic()
    while service.dynamic_config.number_of_subscribers == 0:
        if time.monotonic() - t0 > a.wait_subscriber:
            break
        time.sleep(0.01)

    pattern = (ctypes.c_uint16 * n)(*[(i % 3000) + 500 for i in range(n)])
    for k in range(a.frames):
        sample = publisher.loan_slice_uninit(n)
        h = sample.user_header().contents
        h.frame_id = k + 1
        h.stamp_ns = time.time_ns()
        h.layout_version = 1
        h.width, h.height = a.width, a.height
        h.depth_scale = a.scale
        h.fx, h.fy, h.cx, h.cy = a.fx, a.fy, a.cx, a.cy
        dst = sample.payload().as_ptr()
        if raw is not None:
            off = (k % (len(raw) // (2 * n))) * 2 * n
            ctypes.memmove(dst, raw[off:off + 2 * n], 2 * n)
        else:
            ctypes.memmove(dst, pattern, 2 * n)
        sample.assume_init().send()
        time.sleep(1.0 / a.rate)
    return 0


if __name__ == "__main__":
    sys.exit(main())
