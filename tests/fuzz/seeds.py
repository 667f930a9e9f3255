#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora (tests/fuzz/corpus/<target>/) from real files: the
repository's robot.toml, URDF, camera_info and recorded depth frames, the real Kinect clouds of
the mOSD learn set (cropped to small images, written in each PCD DATA kind), a study scene, and
CAN frames of a recorded candump log; primitives JSON is `gpmp segment`'s output and the
renderer's truth on a recorded frame (tests/fuzz/corpus/primitives_json, written by those
tools). Standard library only.

    tests/fuzz/seeds.py [--mosd DIR] [--candump FILE] [--checkpoint STATE.json] [--scene FILE]
"""
import argparse
import random
import struct
import zlib
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent


def lzf_decompress(data, size):
    out = bytearray()
    i = 0
    while i < len(data):
        ctrl = data[i]
        i += 1
        if ctrl < 32:
            out += data[i : i + ctrl + 1]
            i += ctrl + 1
        else:
            length = ctrl >> 5
            if length == 7:
                length += data[i]
                i += 1
            ref = len(out) - ((ctrl & 0x1F) << 8) - data[i] - 1
            i += 1
            for _ in range(length + 2):
                out.append(out[ref])
                ref += 1
    assert len(out) == size, (len(out), size)
    return bytes(out)


def lzf_literals(data):
    """LZF of literal runs only: valid LZF any decoder reads (no back references)."""
    out = bytearray()
    for i in range(0, len(data), 32):
        chunk = data[i : i + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def read_pcd(path):
    raw = path.read_bytes()
    header, pos = {}, 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode()
        pos = end + 1
        if line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key] = vals
        if key == "DATA":
            break
    w, h = int(header["WIDTH"][0]), int(header["HEIGHT"][0])
    sizes = [int(s) for s in header["SIZE"]]
    kind = header["DATA"][0]
    assert kind == "binary_compressed", kind
    csize, usize = struct.unpack_from("<II", raw, pos)
    flat = lzf_decompress(raw[pos + 8 : pos + 8 + csize], usize)
    # binary_compressed is field-major: each field's values for all points in turn.
    fields, off = [], 0
    for s in sizes:
        fields.append([flat[off + k * s : off + (k + 1) * s] for k in range(w * h)])
        off += s * w * h
    return header, w, h, fields


def crop_pcd(header, w, h, fields, x0, y0, cw, ch, kind):
    idx = [(y0 + y) * w + x0 + x for y in range(ch) for x in range(cw)]
    names, types, sizes = header["FIELDS"], header["TYPE"], header["SIZE"]
    head = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(names)}\nSIZE {' '.join(sizes)}\nTYPE {' '.join(types)}\n"
        f"COUNT {' '.join('1' for _ in names)}\nWIDTH {cw}\nHEIGHT {ch}\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {cw * ch}\nDATA {kind}\n"
    ).encode()
    if kind == "binary":
        body = b"".join(b"".join(f[i] for f in fields) for i in idx)
    elif kind == "binary_compressed":
        flat = b"".join(b"".join(f[i] for i in idx) for f in fields)
        packed = lzf_literals(flat)
        body = struct.pack("<II", len(packed), len(flat)) + packed
    else:
        rows = []
        for i in idx:
            vals = []
            for f, t, s in zip(fields, types, sizes):
                code = {("F", "4"): "<f", ("F", "8"): "<d", ("U", "4"): "<I", ("U", "1"): "<B",
                        ("U", "2"): "<H", ("I", "4"): "<i"}[(t, s)]
                v = struct.unpack(code, f[i])[0]
                vals.append("nan" if v != v else repr(v))
            rows.append(" ".join(vals))
        body = ("\n".join(rows) + "\n").encode()
    return head + body


def png16(w, h, values):
    """A 16-bit grayscale PNG (big-endian samples, filter 0 rows)."""
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))
    rows = b"".join(b"\x00" + struct.pack(f">{w}H", *values[y * w : (y + 1) * w]) for y in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b""))


def read_png16(path):
    raw = path.read_bytes()
    pos, idat, w, h = 8, b"", 0, 0
    while pos < len(raw):
        (n,) = struct.unpack_from(">I", raw, pos)
        tag, data = raw[pos + 4 : pos + 8], raw[pos + 8 : pos + 8 + n]
        if tag == b"IHDR":
            w, h, depth, colour = struct.unpack_from(">IIBB", data)
            assert (depth, colour) == (16, 0), (depth, colour)
        elif tag == b"IDAT":
            idat += data
        pos += 12 + n
    flat, stride, prev, out = zlib.decompress(idat), 2 * w, bytearray(2 * w), []
    for y in range(h):
        f, line = flat[y * (stride + 1)], bytearray(flat[y * (stride + 1) + 1 : (y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - 2] if i >= 2 else 0
            b, c = prev[i], prev[i - 2] if i >= 2 else 0
            if f == 1:
                line[i] = (line[i] + a) & 0xFF
            elif f == 2:
                line[i] = (line[i] + b) & 0xFF
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 0xFF
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 0xFF
        out += struct.unpack(f">{w}H", bytes(line))
        prev = line
    return w, h, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mosd", type=Path, default=REPO.parent / "shared/data/mosd-learn")
    ap.add_argument("--candump", type=Path)
    ap.add_argument("--checkpoint", type=Path)
    ap.add_argument("--scene", type=Path, action="append", default=[])
    a = ap.parse_args()
    corpus = HERE / "corpus"

    def put(target, name, data):
        d = corpus / target
        d.mkdir(parents=True, exist_ok=True)
        (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())

    put("robot_toml", "robot.toml", (REPO / "adapter/robot.toml").read_bytes())
    put("urdf", "ur5e_gripper.urdf", (REPO / "adapter/robots/ur5e_gripper.urdf").read_bytes())
    put("camera_info", "depth_camera_info.yaml",
        (REPO / "adapter/robots/depth_camera_info.yaml").read_bytes())
    put("camera_info", "bench_frame.yaml",
        (REPO / "core/benches/frames/large6_0/camera_info.yaml").read_bytes())
    put("pose", "study_camera", "0.25,-0.9,0.8,0.0,0.0,0.0,1.0")
    put("pose", "auto", "auto")
    for s in a.scene:
        put("scene_toml", s.name, s.read_bytes())
    if a.checkpoint:
        put("checkpoint", "state.json", a.checkpoint.read_bytes())
    # Depth PNGs: recorded frames cropped small (a fuzz execution should take microseconds).
    w, h, d = read_png16(REPO / "core/benches/frames/large6_0/depth.png")
    for (x0, y0, cw, ch) in [(300, 200, 32, 24), (0, 0, 16, 12), (200, 300, 48, 8)]:
        crop = [d[(y0 + y) * w + x0 + x] for y in range(ch) for x in range(cw)]
        put("depth_png", f"large6_0_{x0}_{y0}_{cw}x{ch}.png", png16(cw, ch, crop))
    # PCD: a real Kinect cloud cropped, in each DATA kind.
    if (a.mosd / "learn0.pcd").exists():
        header, w, h, fields = read_pcd(a.mosd / "learn0.pcd")
        for kind in ["ascii", "binary", "binary_compressed"]:
            put("pcd", f"learn0_crop_{kind}.pcd", crop_pcd(header, w, h, fields, 300, 220, 16, 12, kind))
    # The structured targets read any bytes (arbitrary's decoding): a few fixed random inputs
    # of growing length to start from.
    rng = random.Random(1)
    for target in ["can_master", "depth_frame_header", "depth_segment"]:
        for n in [0, 64, 1024, 4096]:
            put(target, f"random_{n}", bytes(rng.randrange(256) for _ in range(n)))
    # CAN frames of a recorded bus, as the wire target reads its input: id (u16, little
    # endian), then the payload.
    if a.candump:
        seen = set()
        for line in a.candump.read_text().splitlines():
            parts = line.split()
            if len(parts) < 3 or "#" not in parts[2]:
                continue
            ident, payload = parts[2].split("#", 1)
            key = (ident, len(payload))
            if key in seen:
                continue
            seen.add(key)
            data = struct.pack("<H", int(ident, 16)) + bytes.fromhex(payload)
            put("can_wire", f"{ident}_{len(payload) // 2}", data)


if __name__ == "__main__":
    main()
