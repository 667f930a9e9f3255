#!/usr/bin/env python3
"""Compare gpmp's belief of one frame with OctoMap's map of the same scan, cell for cell.

    pip install pyoctomap==1.2.2
    gpmp-hil render --size large --objects 6 --seed 1 --out out/frame
    gpmp belief --depth out/frame/depth.png --camera-info out/frame/camera_info.yaml \
        --camera-pose "$(cat out/frame/camera_pose.txt)" --grid 0,0,0,1,0.5,0.5,0.02 \
        --out out/frame/labels.json --world-points out/frame/cloud.xyz
    python3 hil/tools/octomap_agreement.py out/frame/labels.json out/frame/cloud.xyz

OctoMap inserts the scan (every point, full rays, 2 cm leaves aligned with the grid); each
cell is then unknown, free or occupied. The mapping expected: free <-> free; occupied <-> a
primitive index, or occluded where no primitive was fitted; unknown <-> occluded. The bottom
layer (the table's own cells) is left out. Prints the confusion table and the agreement.
"""
import json
import sys

import numpy as np
import pyoctomap


def main(labels_path, cloud_path):
    with open(labels_path) as f:
        b = json.load(f)
    nx, ny, nz = b["dims"]
    ox, oy, oz = b["origin"]
    v = b["voxel"]
    labels = b["labels"]
    rows = np.loadtxt(cloud_path)
    origin, points = rows[0], rows[1:]
    tree = pyoctomap.OcTree(v)
    tree.insertPointCloud(points.astype(np.float64), origin.astype(np.float64), max_range=-1.0)
    ours_kinds = ["free", "occluded", "primitive"]
    theirs_kinds = ["free", "occupied", "unknown"]
    table = {(a, t): 0 for a in ours_kinds for t in theirs_kinds}
    for k in range(1, nz):
        for j in range(ny):
            for i in range(nx):
                lab = labels[i + nx * (j + ny * k)]
                ours = lab if isinstance(lab, str) else "primitive"
                c = np.array([ox + (i + 0.5) * v, oy + (j + 0.5) * v, oz + (k + 0.5) * v])
                node = tree.search(c)
                if node is None:
                    theirs = "unknown"
                else:
                    theirs = "occupied" if tree.isNodeOccupied(node) else "free"
                table[(ours, theirs)] += 1
    agree = table[("free", "free")] + table[("primitive", "occupied")] + table[("occluded", "occupied")] + table[("occluded", "unknown")]
    total = sum(table.values())
    print("gpmp \\ OctoMap  " + "  ".join(f"{t:>9}" for t in theirs_kinds))
    for a in ours_kinds:
        print(f"{a:>14}  " + "  ".join(f"{table[(a, t)]:>9}" for t in theirs_kinds))
    print(f"agreement: {agree}/{total} cells ({100.0 * agree / total:.2f} %), table layer left out")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
