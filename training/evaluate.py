"""Evaluate an exported ONNX model on the val split (our own COCO-style evaluation) and time it.

    .venv/bin/python evaluate.py ../models/uavdet_ir.onnx --sizes 320x256 160x128 --json runs/eval.json
    .venv/bin/python evaluate.py ../models/uavdet_ir.onnx --latency-only --sizes 320x256

Per class: AP50 and AP50-95 (101-point interpolated precision, IoU 0.50:0.05:0.95, greedy matching
by score, each ground-truth box matched once), and precision / recall / F1 at IoU 0.5 for the
detections scoring >= --conf, the mean IoU of the drone boxes matched at IoU 0.5, a drone-vs-rest
confusion table and the false drone boxes per 100 frames of the videos without a drone.
`--history` picks the model's temporal input: `raw` (frame t with t-1, t-2 of its video, as the
pipeline feeds a stream), `aligned` (the earlier frames shifted by the cached phase-correlation
translation) or `still` (every frame alone: [t, t, t]). Candidates below 0.005 are dropped before NMS (at most 100 per frame). Decoding as the Rust side does it for the Ultralytics layout: the
best class per candidate, score threshold, class-aware NMS, boxes mapped back through the
centred letterbox to frame pixels. Evaluation runs ONNX Runtime on one thread; latency on
--latency-threads (2) threads, input tensor only (no decode), after a warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from data import CLASSES, DATASETS, DEFAULT_DATASET, FrameSet, letterbox

IOUS = np.linspace(0.5, 0.95, 10)


def iou_matrix(a, b):
    """a [n, 4], b [m, 4] as x1y1x2y2 -> [n, m]."""
    ix1 = np.maximum(a[:, None, 0], b[None, :, 0])
    iy1 = np.maximum(a[:, None, 1], b[None, :, 1])
    ix2 = np.minimum(a[:, None, 2], b[None, :, 2])
    iy2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(ix2 - ix1, 0, None) * np.clip(iy2 - iy1, 0, None)
    aa = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    ab = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / (aa[:, None] + ab[None] - inter + 1e-9)


def nms(boxes, scores, iou):
    order = np.argsort(-scores)
    keep = []
    while len(order):
        i = order[0]
        keep.append(i)
        if len(order) == 1:
            break
        o = iou_matrix(boxes[i : i + 1], boxes[order[1:]])[0]
        order = order[1:][o <= iou]
    return np.array(keep, int)


def decode(out, conf, iou, max_det, r, pad):
    """out [4+nc, N] -> boxes x1y1x2y2 (frame px), scores, classes."""
    sc = out[4:]
    cls = sc.argmax(0)
    s = sc[cls, np.arange(sc.shape[1])]
    m = s >= conf
    if not m.any():
        return np.zeros((0, 4)), np.zeros(0), np.zeros(0, int)
    cx, cy, w, h = out[:4, m]
    s, cls = s[m], cls[m]
    top = np.argsort(-s)[:300]  # at most 300 candidates into NMS
    cx, cy, w, h, s, cls = cx[top], cy[top], w[top], h[top], s[top], cls[top]
    b = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)
    keep = []
    for c in np.unique(cls):
        idx = np.where(cls == c)[0]
        keep.extend(idx[nms(b[idx], s[idx], iou)])
    keep = np.array(keep, int)
    keep = keep[np.argsort(-s[keep])][:max_det]
    b = b[keep]
    b[:, [0, 2]] = (b[:, [0, 2]] - pad[0]) / r
    b[:, [1, 3]] = (b[:, [1, 3]] - pad[1]) / r
    return b, s[keep], cls[keep]


def ap101(tp, scores, ngt):
    """COCO 101-point interpolated AP from per-detection tp flags."""
    if ngt == 0:
        return float("nan")
    if len(tp) == 0:
        return 0.0
    o = np.argsort(-scores, kind="stable")
    tp = tp[o]
    ctp = np.cumsum(tp)
    cfp = np.cumsum(1 - tp)
    rec = ctp / ngt
    prec = ctp / np.maximum(ctp + cfp, 1e-9)
    prec = np.maximum.accumulate(prec[::-1])[::-1]  # precision envelope
    rs = np.linspace(0, 1, 101)
    idx = np.searchsorted(rec, rs, side="left")
    q = np.where(idx < len(prec), prec[np.minimum(idx, len(prec) - 1)], 0.0)
    return float(q.mean())


def match(det_b, det_s, gt_b):
    """Greedy matching by score at every IoU threshold -> tp [n_det, n_iou]."""
    tp = np.zeros((len(det_b), len(IOUS)))
    if len(det_b) == 0 or len(gt_b) == 0:
        return tp
    ious = iou_matrix(det_b, gt_b)
    order = np.argsort(-det_s, kind="stable")
    for k, t in enumerate(IOUS):
        used = np.zeros(len(gt_b), bool)
        for i in order:
            cand = np.where(~used & (ious[i] >= t))[0]
            if len(cand):
                j = cand[np.argmax(ious[i, cand])]
                used[j] = True
                tp[i, k] = 1
    return tp


def confusion(b, s, c, gb, gc, conf, table):
    """Drone-vs-rest: where each drone box >= conf lands (a drone, another class's object, the
    background) and what became of each drone in the labels (found as drone, as another class,
    missed). Boxes overlapping an object at IoU >= 0.3 count as on it (a 12 px bird boxed 2 px
    off is still the bird)."""
    pd = (c == 0) & (s >= conf)
    if pd.any():
        ious = iou_matrix(b[pd], gb) if len(gb) else np.zeros((pd.sum(), 0))
        for row in ious:
            j = int(np.argmax(row)) if len(row) else -1
            if j >= 0 and row[j] >= 0.5 and gc[j] == 0:
                table["drone_box_on"]["drone"] += 1
            elif j >= 0 and row[j] >= 0.3:
                table["drone_box_on"][CLASSES[gc[j]]] += 1
            else:
                table["drone_box_on"]["background"] += 1
    keep = s >= conf
    for j in np.where(gc == 0)[0]:
        o = iou_matrix(gb[j : j + 1], b[keep])[0] if keep.any() else np.zeros(0)
        hit = o >= 0.5
        if (hit & (c[keep] == 0)).any():
            table["drone_label"]["found_as_drone"] += 1
        elif hit.any():
            table["drone_label"]["found_as_other"] += 1
        else:
            table["drone_label"]["missed"] += 1


def model_input(frames: FrameSet, i, w, h, history):
    stack = frames.stack(i, aligned=history == "aligned", still=history == "still")
    im, r, pad = letterbox(stack, w, h)
    return im.transpose(2, 0, 1)[None].astype(np.float32) / 255.0, r, pad


def evaluate(sess, frames: FrameSet, w, h, conf, iou, every=1, max_det=100, history="raw"):
    nc = len(CLASSES)
    dets = {c: {"tp": [], "s": []} for c in range(nc)}
    ngt = np.zeros(nc, int)
    inp_name = sess.get_inputs()[0].name
    table = {"drone_box_on": {k: 0 for k in ["drone", *CLASSES[1:], "background"]},
             "drone_label": {"found_as_drone": 0, "found_as_other": 0, "missed": 0}}
    ious_matched = []
    neg_frames, neg_drone_boxes = 0, 0
    t0 = time.time()
    n = 0
    for i in range(0, len(frames), every):
        x, r, pad = model_input(frames, i, w, h, history)
        out = sess.run(None, {inp_name: x})[0][0]
        b, s, c = decode(out, 0.005, iou, max_det, r, pad)
        g = frames.boxes[i]
        gb = np.stack([g[:, 1], g[:, 2], g[:, 1] + g[:, 3], g[:, 2] + g[:, 4]], 1) if len(g) else np.zeros((0, 4))
        gc = g[:, 0].astype(int)
        confusion(b, s, c, gb, gc, conf, table)
        if frames.video_class[i] != "DRONE":
            neg_frames += 1
            neg_drone_boxes += int(((c == 0) & (s >= conf)).sum())
        dm = (c == 0) & (s >= conf)
        if dm.any() and (gc == 0).any():
            o = iou_matrix(b[dm], gb[gc == 0])
            used = np.zeros(o.shape[1], bool)
            for k in np.argsort(-s[dm], kind="stable"):
                cand = np.where(~used & (o[k] >= 0.5))[0]
                if len(cand):
                    j = cand[np.argmax(o[k, cand])]
                    used[j] = True
                    ious_matched.append(o[k, j])
        for k in range(nc):
            dm, gm = c == k, gc == k
            ngt[k] += gm.sum()
            if dm.any():
                dets[k]["tp"].append(match(b[dm], s[dm], gb[gm]))
                dets[k]["s"].append(s[dm])
        n += 1
    res = {"size": f"{w}x{h}", "frames": n, "history": history, "conf": conf, "nms_iou": iou, "classes": {},
           "drone_mean_iou": round(float(np.mean(ious_matched)), 4) if ious_matched else None,
           "false_drones_per_100_negative_frames": round(100 * neg_drone_boxes / max(neg_frames, 1), 3),
           "negative_frames": neg_frames, "confusion": table}
    for k, name in enumerate(CLASSES):
        tp = np.concatenate(dets[k]["tp"]) if dets[k]["tp"] else np.zeros((0, len(IOUS)))
        s = np.concatenate(dets[k]["s"]) if dets[k]["s"] else np.zeros(0)
        aps = [ap101(tp[:, j], s, ngt[k]) for j in range(len(IOUS))]
        sel = s >= conf
        ntp = tp[sel, 0].sum()
        p = ntp / max(sel.sum(), 1)
        rcl = ntp / max(ngt[k], 1)
        f1 = 2 * p * rcl / max(p + rcl, 1e-9)
        # best F1 over thresholds (informative only: a threshold picked on val is optimistic)
        o = np.argsort(-s, kind="stable")
        ctp = np.cumsum(tp[o, 0])
        f1s = 2 * ctp / (np.arange(1, len(o) + 1) + ngt[k]) if len(o) else np.zeros(1)
        j = int(np.argmax(f1s))
        res["classes"][name] = {"ap50": round(aps[0], 4), "ap50_95": round(float(np.mean(aps)), 4),
                                "precision": round(float(p), 4), "recall": round(float(rcl), 4),
                                "f1": round(float(f1), 4), "gt": int(ngt[k]),
                                "best_f1": round(float(f1s[j]), 4),
                                "best_f1_conf": round(float(s[o][j]), 3) if len(o) else 0.0}
    res["map50"] = round(float(np.mean([v["ap50"] for v in res["classes"].values()])), 4)
    res["map50_95"] = round(float(np.mean([v["ap50_95"] for v in res["classes"].values()])), 4)
    res["eval_s"] = round(time.time() - t0, 1)
    return res


def latency(model, w, h, threads, runs=200):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(model), so, providers=["CPUExecutionProvider"])
    x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
    for _ in range(20):
        sess.run(None, {"images": x})
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, {"images": x})
        ts.append((time.perf_counter() - t) * 1000)
    ts = np.array(ts)
    return {"median_ms": round(float(np.median(ts)), 2), "p95_ms": round(float(np.percentile(ts, 95)), 2),
            "min_ms": round(float(ts.min()), 2), "threads": threads, "runs": runs,
            "loadavg_1m": round(os.getloadavg()[0], 2)}


def main():
    import onnxruntime as ort

    ap = argparse.ArgumentParser()
    ap.add_argument("model", type=Path)
    ap.add_argument("--sizes", nargs="+", default=["320x256"])
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.5)
    ap.add_argument("--every", type=int, default=1, help="evaluate every EVERY-th labelled val frame")
    ap.add_argument("--history", nargs="+", default=["raw"], choices=["raw", "aligned", "still"])
    ap.add_argument("--latency-threads", type=int, default=2)
    ap.add_argument("--latency-only", action="store_true")
    ap.add_argument("--no-latency", action="store_true")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--data", default=DEFAULT_DATASET, choices=sorted(DATASETS))
    a = ap.parse_args()

    results = {"model": str(a.model), "size_bytes": a.model.stat().st_size, "ort_version": ort.__version__,
               "machine": f"{os.cpu_count()} CPU cores ({os.uname().machine}), shared with other builds", "sizes": {}}
    if not a.latency_only:
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        sess = ort.InferenceSession(str(a.model), so, providers=["CPUExecutionProvider"])
        val = FrameSet("val", a.data)  # val split only
    for size in a.sizes:
        w, h = map(int, size.split("x"))
        for history in a.history:
            r = {}
            if not a.latency_only:
                r = evaluate(sess, val, w, h, a.conf, a.iou, a.every, history=history)
            if not a.no_latency:
                r["latency"] = latency(a.model, w, h, a.latency_threads)
            key = size if len(a.history) == 1 else f"{size}/{history}"
            results["sizes"][key] = r
            print(json.dumps({key: r}), flush=True)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
