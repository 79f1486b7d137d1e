#!/usr/bin/env python3
"""Does camera-motion compensation put a track's prediction where the target is next?

For every labelled object of every val video of ir-drone and every pair of consecutive frames
(t - 1, t) in which it is labelled, the "prediction" is its box at t - 1 carried to t: as it is
(no compensation), or moved by the camera motion `uavtrack gmc --video` estimated for frame t
(centre through the warp, size by its scale). Reported: the share of predictions that overlap
the object's box at t (IoU > 0) and their mean IoU, over all pairs and over the pairs where the
camera moves (ECC's or sparseOptFlow's shift > 2 px: the pan/tilt unit slewing). Labels, not
detections, are the "next box", so the detector's misses do not blur the figure.

    python3 benchmarks/gmc_slew.py [--split val] [--out benchmarks/results/gmc-slew-val.json]
        [--methods orb,orb_adalam] [--bin path/to/another/uavtrack] [--every 4]   (A/B of two builds)
"""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"
METHODS = ["ecc", "sparseOptFlow", "orb", "orb_adalam"]
MOVING_PX = 2.0
MOVING_BY = ("ecc", "sparseOptFlow")


def iou(a, b):
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[0] + a[2], b[0] + b[2]), min(a[1] + a[3], b[1] + b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def warp_box(m, b):
    cx, cy = b[0] + b[2] / 2, b[1] + b[3] / 2
    nx = m[0][0] * cx + m[0][1] * cy + m[0][2]
    ny = m[1][0] * cx + m[1][1] * cy + m[1][2]
    s = abs(m[0][0] * m[1][1] - m[0][1] * m[1][0]) ** 0.5
    w, h = b[2] * s, b[3] * s
    return [nx - w / 2, ny - h / 2, w, h]


def estimates(binary, video, method):
    out = subprocess.run([str(binary), "gmc", "--method", method, "--video", str(video)],
                         check=True, capture_output=True, text=True).stdout
    return [json.loads(line) for line in out.splitlines()]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--split", default="val")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--methods", default=",".join(METHODS),
                    help="methods to score (ecc and sparseOptFlow always run: they find the moving frames)")
    ap.add_argument("--every", type=int, default=1, help="every k-th video of the split only")
    ap.add_argument("--bin", type=Path, help="another uavtrack binary (default: this tree's release build)")
    a = ap.parse_args()
    if a.bin is None:
        subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    binary = a.bin or BIN
    methods = [m for m in METHODS if m in a.methods.split(",") or m in MOVING_BY]
    root = Path(a.shared) / "data" / "ir-drone" / a.split
    rows = {k: {"all": [], "moving": []} for k in ["none", *methods]}
    ms = {m: [] for m in methods}
    rejected = {m: 0 for m in methods}
    frames_moving = frames_total = 0
    for label in sorted(root.glob("*.json"))[::a.every]:
        objects = json.loads(label.read_text())["objects"]
        est = {m: estimates(binary, label.with_suffix(".mp4"), m) for m in methods}
        for m in methods:
            ms[m] += [e["ms"] for e in est[m][1:]]
            rejected[m] += sum(e["warp"] is None for e in est[m][1:])
        for t in range(1, min(len(objects), *(len(est[m]) for m in methods))):
            warps = {m: est[m][t]["warp"] for m in methods}
            # The frames the camera moves are found by the two dense estimators, which agree to
            # 0.01 px with OpenCV on real pairs; the feature-matching ones are only scored.
            shifts = [abs(w[0][2]) + abs(w[1][2]) if w else 0.0
                      for m, w in warps.items() if m in MOVING_BY]
            moving = max(shifts) > MOVING_PX
            frames_total += 1
            frames_moving += moving
            prev = {o["id"]: o["box"] for o in objects[t - 1]}
            for o in objects[t]:
                b0 = prev.get(o["id"])
                if b0 is None:
                    continue
                preds = {"none": b0, **{m: warp_box(w, b0) if w else b0 for m, w in warps.items()}}
                for k, p in preds.items():
                    v = iou(p, o["box"])
                    rows[k]["all"].append(v)
                    if moving:
                        rows[k]["moving"].append(v)

    def stats(v):
        return {"pairs": len(v), "overlap": round(sum(x > 0 for x in v) / max(len(v), 1), 4),
                "mean_iou": round(sum(v) / max(len(v), 1), 4)}

    def median(v):
        v = sorted(v)
        return round(v[len(v) // 2], 3) if v else None

    result = {
        "split": a.split,
        "frames": frames_total,
        "frames_moving": frames_moving,
        "prediction": {k: {s: stats(v) for s, v in r.items()} for k, r in rows.items()},
        "ms_median": {m: median(v) for m, v in ms.items()},
        "rejected_frames": rejected,
    }
    print(json.dumps(result, indent=1))
    if a.out:
        a.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    sys.exit(main())
