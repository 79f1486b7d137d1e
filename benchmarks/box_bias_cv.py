#!/usr/bin/env python3
"""Which box-size correction to bake into the exported detector, chosen on train only.

    training/.venv/bin/python benchmarks/box_bias_cv.py \
        --heldout training/runs/v3_fold0/heldout-dets-raw training/runs/v3_fold1/heldout-dets-raw \
        --insample training/runs/v3_fold0/insample-dets-raw training/runs/v3_fold1/insample-dets-raw \
        --labels ../shared/data/ir-drone/train --out benchmarks/results/box-bias-cv.md

Each --heldout folder holds one cross-validation detector's raw detections (no size offset) of the
train videos it never saw; --insample the same detector's detections of 30 drone videos it trained
on (what `training/finalize.sh` fits the offset on today). A correction is fitted on one fold
detector and scored on the other's held-out videos, so every figure is a new detector on unseen
videos, as the bundled model meets val and the field.

Corrections (applied about the box centre, at least 1 px):
- none;
- in-sample offset: mean (label - box) width and height on the detector's own training videos
  (today's recipe, `fit_box_bias.py`);
- held-out offset: the same mean on unseen-video detections;
- held-out IoU offset: the constant (bw, bh) that maximises mean IoU on unseen-video detections;
- held-out affine: w' = w + a + b (w - w0), h' likewise (least squares), for a size-dependent error.

Pairs: each drone box >= --conf matched to a labelled drone at IoU >= --iou (as fit_box_bias.py).
Scores: mean IoU of the pairs and the share of them at IoU >= 0.5 (what AP50 counts as found).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "training"))
from fit_box_bias import iou, pairs  # noqa: E402


def arrays(dets: Path, labels: Path, conf: float, min_iou: float):
    rows = pairs(dets, labels, conf)
    d = np.array([r[3] for r in rows], float).reshape(-1, 4)
    g = np.array([r[4] for r in rows], float).reshape(-1, 4)
    keep = iou(d, g) >= min_iou
    return d[keep], g[keep]


def resize(d: np.ndarray, w: np.ndarray, h: np.ndarray) -> np.ndarray:
    w, h = np.maximum(w, 1.0), np.maximum(h, 1.0)
    c = d[:, :2] + d[:, 2:] / 2
    return np.c_[c[:, 0] - w / 2, c[:, 1] - h / 2, w, h]


def offset(bw: float, bh: float):
    return lambda d: resize(d, d[:, 2] + bw, d[:, 3] + bh)


def fit_mean(d, g):
    return offset((g[:, 2] - d[:, 2]).mean(), (g[:, 3] - d[:, 3]).mean()), None


def fit_iou(d, g):
    grid = np.arange(-1.0, 3.01, 0.1)
    best = max(((bw, bh) for bw in grid for bh in grid), key=lambda b: iou(offset(*b)(d), g).mean())
    return offset(*best), [round(float(v), 2) for v in best]


def fit_affine(d, g):
    coef = []
    for k in (2, 3):
        x = d[:, k] - d[:, k].mean()
        A = np.c_[np.ones_like(x), x]
        (a, b), *_ = np.linalg.lstsq(A, g[:, k] - d[:, k], rcond=None)
        coef.append((a, b, d[:, k].mean()))
    (aw, bw, w0), (ah, bh, h0) = coef
    f = lambda e: resize(e, e[:, 2] + aw + bw * (e[:, 2] - w0), e[:, 3] + ah + bh * (e[:, 3] - h0))  # noqa: E731
    return f, [round(float(v), 3) for v in (aw, bw, w0, ah, bh, h0)]


def score(f, d, g):
    o = iou(f(d), g)
    return float(o.mean()), float((o >= 0.5).mean())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--heldout", type=Path, nargs=2, required=True, help="fold 0 and fold 1 held-out detections")
    ap.add_argument("--insample", type=Path, nargs=2, help="the same detectors on their own training videos")
    ap.add_argument("--labels", type=Path, required=True)
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.3)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    held = [arrays(p, a.labels, a.conf, a.iou) for p in a.heldout]
    ins = [arrays(p, a.labels, a.conf, a.iou) for p in a.insample] if a.insample else None
    methods = {"none": lambda d, g: (offset(0.0, 0.0), None), "held-out offset": fit_mean,
               "held-out IoU offset": fit_iou, "held-out affine": fit_affine}
    results = {}
    for k in (0, 1):
        test_d, test_g = held[k]
        fit_d, fit_g = held[1 - k]
        for name, fit in methods.items():
            f, params = fit(fit_d, fit_g)
            if params is None and name == "held-out offset":
                params = [round(float((fit_g[:, i] - fit_d[:, i]).mean()), 3) for i in (2, 3)]
            results.setdefault(name, []).append((score(f, test_d, test_g), params))
        if ins:
            # Today's recipe: the offset the tested detector fits on its own training videos.
            f, _ = fit_mean(*ins[k])
            params = [round(float((ins[k][1][:, i] - ins[k][0][:, i]).mean()), 3) for i in (2, 3)]
            results.setdefault("in-sample offset (today's recipe)", []).append((score(f, test_d, test_g), params))
    lines = ["# Box-size correction chosen on train folds (each fitted on one fold detector, scored on the other's unseen videos)", "",
             "`python3 benchmarks/box_bias_cv.py --heldout " + " ".join(map(str, a.heldout))
             + (" --insample " + " ".join(map(str, a.insample)) if a.insample else "") + f" --labels {a.labels}`", "",
             f"Pairs: drone boxes >= {a.conf} matched to a labelled drone at IoU >= {a.iou}: "
             f"{len(held[0][0])} (fold 0 held-out), {len(held[1][0])} (fold 1 held-out).", "",
             "| correction | mean IoU, fold 0 videos | fold 1 videos | IoU >= 0.5, fold 0 | fold 1 | applied to fold 0 / fold 1 |",
             "| --- | --- | --- | --- | --- | --- |"]
    for name, rs in results.items():
        (m0, r0), p0 = rs[0]
        (m1, r1), p1 = rs[1]
        lines.append(f"| {name} | {m0:.4f} | {m1:.4f} | {r0:.4f} | {r1:.4f} | {p0} / {p1} |")
    both_d = np.concatenate([h[0] for h in held])
    both_g = np.concatenate([h[1] for h in held])
    offsets = [round(float((both_g[:, i] - both_d[:, i]).mean()), 3) for i in (2, 3)]
    lines += ["", f"Fitted on both folds' held-out pairs: offset {offsets}, affine (a_w, b_w, w0, a_h, b_h, h0) "
              f"{fit_affine(both_d, both_g)[1]}."]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
