"""Targets and loss (TTFNet-style: gaussian centre heatmap + gaussian-weighted GIoU box regression).

Heatmap: per class, an elliptical gaussian per object at stride 4 (sigma from alpha * box size,
with a floor so that 8 px targets still get a spot), exactly 1 at the centre cell; penalty-reduced
focal loss (CenterNet). Boxes: every cell near the centre (box shrunk by beta) regresses the
distances to the four sides; GIoU loss weighted by the gaussian and by log(area), so small and
large objects both count.
"""

from __future__ import annotations

import numpy as np
import torch

from model import STRIDE

ALPHA, BETA = 0.54, 0.54
# Confusion weights: the focal loss's negative term counts this much more in the channel of another
# class around an object's centre (a bird's spot in the drone channel is the costly mistake).
HARD_NEG_DRONE, HARD_NEG_OTHER = 4.0, 2.0


def _gauss(fw, fh, cx, cy, sx, sy):
    xs = np.arange(fw, dtype=np.float32) + 0.5
    ys = np.arange(fh, dtype=np.float32) + 0.5
    return np.exp(-((xs[None] - cx) ** 2) / (2 * sx * sx) - ((ys[:, None] - cy) ** 2) / (2 * sy * sy))


def make_targets(boxes: np.ndarray, nc: int, h: int, w: int):
    """boxes [n, 5] (cls, x, y, w, h) in input px -> heat [nc, fh, fw], box [4, fh, fw] (x1y1x2y2),
    weight [fh, fw], negative weight [nc, fh, fw] (confusion weights, 1 elsewhere)."""
    fh, fw = h // STRIDE, w // STRIDE
    heat = np.zeros((nc, fh, fw), np.float32)
    tbox = np.zeros((4, fh, fw), np.float32)
    wt = np.zeros((fh, fw), np.float32)
    negw = np.ones((nc, fh, fw), np.float32)
    if len(boxes) == 0:
        return heat, tbox, wt, negw
    order = np.argsort(-(boxes[:, 3] * boxes[:, 4]))  # large first, small ones overwrite
    for k in order:
        c, x, y, bw, bh = boxes[k]
        c = int(c)
        cx, cy = (x + bw / 2) / STRIDE, (y + bh / 2) / STRIDE
        ci, cj = min(int(cx), fw - 1), min(int(cy), fh - 1)
        sx = max((2 * ALPHA * bw / 2 / STRIDE + 1) / 6, 0.45)
        sy = max((2 * ALPHA * bh / 2 / STRIDE + 1) / 6, 0.45)
        g = _gauss(fw, fh, ci + 0.5, cj + 0.5, sx, sy)
        heat[c] = np.maximum(heat[c], g)
        heat[c, cj, ci] = 1.0
        spot = g > 0.3
        for o in range(nc):
            if o != c:
                negw[o][spot] = np.maximum(negw[o][spot], HARD_NEG_DRONE if o == 0 else HARD_NEG_OTHER)
        # regression region: box shrunk by beta around its centre, plus the centre cell
        rx, ry = max(BETA * bw / 2 / STRIDE, 0.5), max(BETA * bh / 2 / STRIDE, 0.5)
        xs = np.arange(fw, dtype=np.float32) + 0.5
        ys = np.arange(fh, dtype=np.float32) + 0.5
        m = (np.abs(xs[None] - cx) <= rx) & (np.abs(ys[:, None] - cy) <= ry)
        m[cj, ci] = True
        gr = _gauss(fw, fh, cx, cy, max(rx / 1.5, 0.4), max(ry / 1.5, 0.4)) * m
        gr = gr / gr.sum() * np.log(max(bw * bh, 4.0))
        tbox[:, m] = np.array([x, y, x + bw, y + bh], np.float32)[:, None]
        wt[m] = gr[m]
    return heat, tbox, wt, negw


def focal_loss(logits, target, negw=None):
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1).float()
    neg = 1 - pos
    pos_l = -torch.log(p) * (1 - p) ** 2 * pos
    neg_l = -torch.log(1 - p) * p**2 * (1 - target) ** 4 * neg
    if negw is not None:
        neg_l = neg_l * negw
    npos = pos.sum().clamp(min=1)
    return (pos_l.sum() + neg_l.sum()) / npos


def giou_loss(ltrb, tbox, wt):
    """ltrb [B, 4, fh, fw] predicted distances (px); tbox [B, 4, fh, fw] target x1y1x2y2; wt [B, fh, fw]."""
    b, _, fh, fw = ltrb.shape
    m = wt > 0
    if m.sum() == 0:
        return ltrb.sum() * 0
    ys = (torch.arange(fh, dtype=ltrb.dtype) + 0.5).view(1, fh, 1).expand(b, fh, fw) * STRIDE
    xs = (torch.arange(fw, dtype=ltrb.dtype) + 0.5).view(1, 1, fw).expand(b, fh, fw) * STRIDE
    l, t, r, bt = [ltrb[:, i][m] for i in range(4)]
    px1, py1, px2, py2 = xs[m] - l, ys[m] - t, xs[m] + r, ys[m] + bt
    tx1, ty1, tx2, ty2 = [tbox[:, i][m] for i in range(4)]
    iw = (torch.min(px2, tx2) - torch.max(px1, tx1)).clamp(min=0)
    ih = (torch.min(py2, ty2) - torch.max(py1, ty1)).clamp(min=0)
    inter = iw * ih
    union = (px2 - px1) * (py2 - py1) + (tx2 - tx1) * (ty2 - ty1) - inter + 1e-6
    iou = inter / union
    cw = torch.max(px2, tx2) - torch.min(px1, tx1)
    ch = torch.max(py2, ty2) - torch.min(py1, ty1)
    carea = cw * ch + 1e-6
    giou = iou - (carea - union) / carea
    w = wt[m]
    return ((1 - giou) * w).sum() / (w.sum() + 1e-6)
