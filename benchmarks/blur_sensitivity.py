#!/usr/bin/env python3
"""How much does motion blur cost the thermal detector, and how much could deconvolution give
back? The feasibility check behind issue 12's hybrid deblurring, on train only.

A cross-validation detector (the v3 fold-0 one: `training/checkpoints/uavdet_ir_v3_fold0.pt`)
runs on the train videos it never saw (`benchmarks/results/fold0-held-out.txt`), one labelled
frame in `--every`, under each condition:
- sharp: the frames as they are;
- blur L: every frame of the temporal stack blurred by a horizontal linear motion PSF of L px
  (the pan/tilt unit slews sideways);
- blur L + RL: that, restored by Richardson-Lucy (`--iterations`) with the true PSF: an upper
  bound for a deconvolution that has to take its PSF from the camera-motion estimate;
- sharp + RL: a sharp frame "restored" with a 5-px PSF, what deblurring does to a frame that
  did not need it (DC-MOT's "negative effect").
Reported: drone AP50, AP50-95, precision and recall at the card's threshold, mean IoU.

    training/.venv/bin/python benchmarks/blur_sensitivity.py [--every 10] [--fold 0|1] [--smoothing] [--json FILE]

`--smoothing` runs isotropic Gaussian smoothing of sharp frames instead (does smoothing help the
detector, as the blur rows suggest?); `--fold 1` the fold-1 detector on its own held-out videos.

Needs the training venv (torch, onnxruntime, opencv) and the ir-drone train cache (data.py).
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import onnxruntime as ort

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "training"))
from data import FrameSet  # noqa: E402
from evaluate import evaluate  # noqa: E402


def motion_psf(length):
    k = np.zeros((1, length), np.float32)
    k[0, :] = 1.0 / length
    return k


def richardson_lucy(img, psf, iterations):
    """Richardson-Lucy deconvolution of a grey image (float, 0..255) with `psf`."""
    est = np.full_like(img, img.mean())
    flipped = psf[::-1, ::-1]
    for _ in range(iterations):
        conv = cv2.filter2D(est, -1, psf, borderType=cv2.BORDER_REFLECT)
        est *= cv2.filter2D(img / np.maximum(conv, 1e-3), -1, flipped, borderType=cv2.BORDER_REFLECT)
    return est


class Degraded(FrameSet):
    """The cached frames, blurred and/or restored as a condition says, on the fly."""

    def __init__(self, blur, restore, iterations, sigma=0.0):
        super().__init__("train")
        self.blur, self.restore, self.iterations, self.sigma = blur, restore, iterations, sigma

    def stack(self, i, gap=1, aligned=False, still=False):
        s = super().stack(i, gap, aligned, still).astype(np.float32)
        out = []
        for c in range(s.shape[2]):
            f = s[:, :, c]
            if self.blur:
                f = cv2.filter2D(f, -1, motion_psf(self.blur), borderType=cv2.BORDER_REFLECT)
            if self.restore:
                f = richardson_lucy(f, motion_psf(self.restore), self.iterations)
            if self.sigma:
                f = cv2.GaussianBlur(f, (0, 0), self.sigma, borderType=cv2.BORDER_REFLECT)
            out.append(f)
        return np.clip(np.stack(out, -1), 0, 255).astype(np.uint8)


class Subset:
    """Only the frames of the given videos, every `every`-th."""

    def __init__(self, frames, videos, every):
        self.f = frames
        keep = set(videos)
        self.idx = [i for name, _, s, n in frames.videos if name in keep for i in range(s, s + n, every)]
        self.boxes = [frames.boxes[i] for i in self.idx]
        self.video_class = [frames.video_class[i] for i in self.idx]

    def __len__(self):
        return len(self.idx)

    def stack(self, i, aligned=False, still=False):
        return self.f.stack(self.idx[i], aligned=aligned, still=still)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--smoothing", action="store_true",
                    help="instead: isotropic Gaussian smoothing (sigma 0.7, 1, 1.5, 2) of sharp frames")
    ap.add_argument("--fold", type=int, default=0, choices=[0, 1],
                    help="the cross-validation detector and its held-out videos")
    a = ap.parse_args()
    onnx_path = ROOT / "training" / "runs" / f"v3_fold{a.fold}" / "raw.onnx"
    if not onnx_path.exists():
        onnx_path.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "export.py", f"checkpoints/uavdet_ir_v3_fold{a.fold}.pt", str(onnx_path)],
                       cwd=ROOT / "training", check=True, capture_output=True)
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
    videos = (ROOT / "benchmarks" / "results" / f"fold{a.fold}-held-out.txt").read_text().split()
    conditions = [("sharp", 0, 0, 0), ("blur 3", 3, 0, 0), ("blur 5", 5, 0, 0), ("blur 9", 9, 0, 0),
                  ("blur 5 + RL", 5, 5, 0), ("blur 9 + RL", 9, 9, 0), ("sharp + RL 5", 0, 5, 0)]
    if a.smoothing:
        conditions = [("sharp", 0, 0, 0)] + [(f"gaussian sigma {g}", 0, 0, g) for g in (0.7, 1.0, 1.5, 2.0)]
    results = {}
    print("| condition | frames | drone AP50 | AP50-95 | P | R | mean IoU |")
    print("|---|---|---|---|---|---|---|")
    for name, blur, restore, sigma in conditions:
        frames = Subset(Degraded(blur, restore, a.iterations, sigma), videos, a.every)
        r = evaluate(sess, frames, 320, 256, 0.44, 0.5)
        d = r["classes"]["drone"]
        results[name] = r
        print(f"| {name} | {r['frames']} | {d['ap50']:.3f} | {d['ap50_95']:.3f} | {d['precision']:.3f} | "
              f"{d['recall']:.3f} | {r['drone_mean_iou']} |", flush=True)
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    sys.exit(main())
