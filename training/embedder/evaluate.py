"""Re-identification of the embedder on the videos with several objects (a diagnostic; the
figures that count are the trackers' on `benchmarks/mot_irdrone.py`).

For every video of the split with several labelled objects, every frame t and gap d: each object
at t is matched to the nearest (cosine) object at t + d; rank-1 = the share matched to itself.
"pixels" is the baseline of the crop's own grey values (zero mean, unit length).

    python3 embedder/evaluate.py ../models/uavemb_ir.onnx [--split val] [--gaps 1 10 30]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import onnxruntime as ort
import torch
import torch.nn.functional as F

import crops as C


def runtime_crops(cached: np.ndarray) -> np.ndarray:
    """The run-time crop (the central 1 / TRAIN_CONTEXT of each cached crop) at SIZE."""
    x = torch.from_numpy(cached).float()[:, None] / 255.0
    theta = torch.zeros(len(x), 2, 3)
    theta[:, 0, 0] = theta[:, 1, 1] = 1.0 / C.TRAIN_CONTEXT
    grid = F.affine_grid(theta, (len(x), 1, C.SIZE, C.SIZE), align_corners=False)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="border",
                         align_corners=False).numpy()


def pixels(x: np.ndarray) -> np.ndarray:
    v = x.reshape(len(x), -1)
    v = v - v.mean(1, keepdims=True)
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def rank1(emb, ident, video, frame, gaps):
    out = {}
    for d in gaps:
        hit = total = 0
        for v in np.unique(video):
            rows = np.flatnonzero(video == v)
            if len(np.unique(ident[rows])) < 2:
                continue
            by_t = {}
            for r in rows:
                by_t.setdefault(int(frame[r]), []).append(r)
            for t, a in by_t.items():
                b = by_t.get(t + d)
                if not b or len(b) < 2:
                    continue
                sim = emb[a] @ emb[b].T
                best = np.array(b)[sim.argmax(1)]
                hit += int((ident[best] == ident[a]).sum())
                total += len(a)
        out[d] = {"rank1": hit / max(total, 1), "queries": total}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("onnx")
    ap.add_argument("--split", default="val")
    ap.add_argument("--gaps", type=int, nargs="+", default=[1, 10, 30])
    a = ap.parse_args()
    d = np.load(C.cache_path(a.split))
    x = runtime_crops(d["crops"])
    sess = ort.InferenceSession(a.onnx, providers=["CPUExecutionProvider"])
    emb = np.concatenate([sess.run(None, {"crops": x[i:i + 512]})[0] for i in range(0, len(x), 512)])
    report = {name: rank1(e, d["ident"], d["video"], d["frame"], a.gaps)
              for name, e in [("model", emb), ("pixels", pixels(x))]}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
