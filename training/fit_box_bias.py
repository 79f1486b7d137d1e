"""Fit the box-size offset between the detector's drone boxes and the labels, on train.

    ../target/release/uavtrack detect --input <train videos> --detector MODEL --out DIR
    .venv/bin/python fit_box_bias.py DIR --labels ../../shared/data/ir-drone/train

Every drone box >= --conf that overlaps a labelled drone at IoU >= --iou is a match; the
offset is the mean of (label - box) width and height, in pixels of the 320x256 frames (the
model's native input, so input and frame pixels agree). Prints the offsets and the mean IoU
before and after applying them; `export.py --box-bias BW BH` bakes them into the model.
`--apply OUT` also writes the detections with the fitted offsets to OUT, as the model exported
with them would give them (every class; size + offset about the same centre, at least 1 px), so a
tracker can be tuned on them without exporting and detecting again.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def iou(a, b):
    ix = np.clip(np.minimum(a[:, 0] + a[:, 2], b[:, 0] + b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, 1] + a[:, 3], b[:, 1] + b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = ix * iy
    return inter / (a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3] - inter)


def pairs(dets: Path, labels: Path, conf: float):
    """(frame, video, score, box, label) for every drone box >= conf and labelled drone of its frame."""
    rows = []
    for f in sorted(dets.glob("*.txt")):
        lab_path = labels / f"{f.stem}.json"
        if not lab_path.exists():
            continue
        lab = json.loads(lab_path.read_text())
        for line in f.read_text().splitlines():
            p = line.split(",")
            if len(p) < 8 or int(p[7]) != 0 or float(p[6]) < conf:
                continue
            t = int(p[0]) - 1
            box = [float(v) for v in p[2:6]]
            for o in lab["objects"][t] if t < len(lab["objects"]) else []:
                if o["cls"] == "DRONE":
                    rows.append((t, f.stem, float(p[6]), box, o["box"]))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dets", type=Path)
    ap.add_argument("--labels", type=Path, required=True)
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.3)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--apply", type=Path, metavar="OUT", help="write the offset detections here")
    a = ap.parse_args()
    rows = pairs(a.dets, a.labels, a.conf)
    d = np.array([r[3] for r in rows], float).reshape(-1, 4)
    g = np.array([r[4] for r in rows], float).reshape(-1, 4)
    o = iou(d, g)
    m = o >= a.iou
    bw, bh = (g[m, 2] - d[m, 2]).mean(), (g[m, 3] - d[m, 3]).mean()
    c = d[:, :2] + d[:, 2:] / 2
    fixed = np.c_[c[:, 0] - (d[:, 2] + bw) / 2, c[:, 1] - (d[:, 3] + bh) / 2, d[:, 2] + bw, d[:, 3] + bh]
    res = {"matched": int(m.sum()), "box_bias": [round(float(bw), 3), round(float(bh), 3)],
           "mean_iou_before": round(float(o[m].mean()), 4), "mean_iou_after": round(float(iou(fixed, g)[m].mean()), 4),
           "centre_error_px": [round(float(v), 3) for v in np.abs(c - (g[:, :2] + g[:, 2:] / 2))[m].mean(0)]}
    print(json.dumps(res))
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    if a.apply:
        apply_bias(a.dets, a.apply, bw, bh)


def apply_bias(src: Path, dest: Path, bw: float, bh: float):
    import shutil

    dest.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():
        if f.suffix != ".txt" or f.name == "classes.txt":
            shutil.copy(f, dest / f.name)
            continue
        out = []
        for line in f.read_text().splitlines():
            p = line.split(",")
            x, y, w, h = map(float, p[2:6])
            nw, nh = max(1.0, w + bw), max(1.0, h + bh)
            p[2:6] = [f"{x + (w - nw) / 2:.2f}", f"{y + (h - nh) / 2:.2f}", f"{nw:.2f}", f"{nh:.2f}"]
            out.append(",".join(p))
        (dest / f.name).write_text("\n".join(out) + "\n" if out else "")


if __name__ == "__main__":
    main()
