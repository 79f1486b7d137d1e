#!/usr/bin/env python3
"""Where the matched drone boxes lose IoU: centre or size, and how much of the size error is a
per-video offset (the labels' margin differs from video to video) that no detector can read from
the image.

    python3 benchmarks/box_iou_ceiling.py training/runs/fold0/heldout-dets \
        --labels ../shared/data/ir-drone/train --out benchmarks/results/box-iou-ceiling.md

DETS is a `uavtrack detect --out` folder (MOT rows: frame, id, x, y, w, h, score, class); each
labelled drone is matched to the drone detection (score >= --score) with the highest IoU >= 0.5.
Rows of the report (mean IoU over the matched pairs):
- as detected;
- centre only: the label's size at the detection's centre (the IoU left if sizes were perfect);
- size only: the detection's size at the label's centre;
- per-video size offset removed: each video's mean width/height error subtracted (an oracle that
  knows each video's labelling margin);
- perfect-convention detector: exact centre and the population's mean margin, so only the
  per-video offsets of the labels remain. If the per-video offsets were the detector's own, its
  width would explain them; the report prints that correlation (near 0: the offsets are the labels').
  This is the mean IoU a detector that is right on average could reach on these labels.
"""

from __future__ import annotations

import argparse
import json
import statistics as st
from pathlib import Path


def iou(a, b):
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    iw = max(0.0, min(ax + aw, bx + bw) - max(ax, bx))
    ih = max(0.0, min(ay + ah, by + bh) - max(ay, by))
    inter = iw * ih
    return inter / (aw * ah + bw * bh - inter)


def centred(cx, cy, w, h):
    return (cx - w / 2, cy - h / 2, w, h)


def matched_pairs(dets_dir: Path, labels: Path, score: float):
    """{video: [(det box, label box)]} for the drone videos of DETS."""
    pairs = {}
    for f in sorted(dets_dir.glob("*.txt")):
        lab_path = labels / f"{f.stem}.json"
        if not lab_path.exists():
            continue
        lab = json.loads(lab_path.read_text())
        dets = {}
        for line in f.read_text().splitlines():
            p = line.split(",")
            if int(p[7]) != 0 or float(p[6]) < score:
                continue
            dets.setdefault(int(p[0]) - 1, []).append(tuple(float(v) for v in p[2:6]))
        for t, objs in enumerate(lab["objects"]):
            for o in objs:
                if str(o["cls"]).upper() != "DRONE":
                    continue
                best = max(dets.get(t, []), key=lambda d: iou(d, o["box"]), default=None)
                if best is not None and iou(best, o["box"]) >= 0.5:
                    pairs.setdefault(f.stem, []).append((best, tuple(o["box"])))
    return pairs


def corr(xs, ys):
    mx, my = st.mean(xs), st.mean(ys)
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys))
    return sxy / (sum((x - mx) ** 2 for x in xs) * sum((y - my) ** 2 for y in ys)) ** 0.5


def analyse(pairs):
    rows = {"as detected": [], "centre only (label size at the detection's centre)": [],
            "size only (detection size at the label's centre)": [],
            "per-video size offset removed (oracle)": [],
            "perfect-convention detector (only the labels' per-video offsets)": []}
    offsets = {v: (st.mean(d[2] - g[2] for d, g in ps), st.mean(d[3] - g[3] for d, g in ps)) for v, ps in pairs.items()}
    all_pairs = [p for ps in pairs.values() for p in ps]
    mean_dw = st.mean(d[2] - g[2] for d, g in all_pairs)
    mean_dh = st.mean(d[3] - g[3] for d, g in all_pairs)
    for v, ps in pairs.items():
        ow, oh = offsets[v]
        for d, g in ps:
            dcx, dcy = d[0] + d[2] / 2, d[1] + d[3] / 2
            gcx, gcy = g[0] + g[2] / 2, g[1] + g[3] / 2
            rows["as detected"].append(iou(d, g))
            rows["centre only (label size at the detection's centre)"].append(iou(centred(dcx, dcy, g[2], g[3]), g))
            rows["size only (detection size at the label's centre)"].append(iou(centred(gcx, gcy, d[2], d[3]), g))
            rows["per-video size offset removed (oracle)"].append(iou(centred(dcx, dcy, d[2] - ow, d[3] - oh), g))
            rows["perfect-convention detector (only the labels' per-video offsets)"].append(
                iou(centred(gcx, gcy, g[2] + ow - mean_dw, g[3] + oh - mean_dh), g))
    det_w = [st.mean(d[2] for d, _ in pairs[v]) for v in pairs]
    off_w = [offsets[v][0] for v in pairs]
    return {k: st.mean(v) for k, v in rows.items()}, {
        "pairs": len(all_pairs), "videos": len(pairs),
        "abs_centre_err_px": st.mean(abs((d[0] + d[2] / 2) - (g[0] + g[2] / 2)) + abs((d[1] + d[3] / 2) - (g[1] + g[3] / 2)) for d, g in all_pairs) / 2,
        "abs_w_err_px": st.mean(abs(d[2] - g[2]) for d, g in all_pairs),
        "abs_h_err_px": st.mean(abs(d[3] - g[3]) for d, g in all_pairs),
        "sd_video_offset_w_px": st.pstdev(off_w), "sd_video_offset_h_px": st.pstdev(o[1] for o in offsets.values()),
        "corr_video_offset_w_vs_det_w": corr(off_w, det_w),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dets", type=Path, nargs="+", help="uavtrack detect --out folders (pooled)")
    ap.add_argument("--labels", type=Path, required=True)
    ap.add_argument("--score", type=float, default=0.44, help="drone score threshold (the card's)")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    pairs = {}
    for d in a.dets:
        pairs.update(matched_pairs(d, a.labels, a.score))
    means, info = analyse(pairs)
    lines = [f"# Matched drone box IoU: where it is lost ({', '.join(str(d) for d in a.dets)}, score >= {a.score})", "",
             f"`python3 benchmarks/box_iou_ceiling.py {' '.join(str(d) for d in a.dets)} --labels {a.labels} --score {a.score}`", "",
             f"{info['pairs']} matched drone boxes in {info['videos']} videos; mean |centre error| {info['abs_centre_err_px']:.2f} px per axis, "
             f"mean |width error| {info['abs_w_err_px']:.2f} px, |height error| {info['abs_h_err_px']:.2f} px; per-video mean size offsets "
             f"have s.d. {info['sd_video_offset_w_px']:.2f} px (w) / {info['sd_video_offset_h_px']:.2f} px (h), and their correlation "
             f"with the detector's mean width per video is {info['corr_video_offset_w_vs_det_w']:.2f}.", "",
             "| boxes | mean IoU |", "| --- | --- |"]
    lines += [f"| {k} | {v:.3f} |" for k, v in means.items()]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
