#!/usr/bin/env python3
"""Our Richardson-Lucy (`src/deblur/richardson_lucy.rs`, run by `uavtrack deblur`) against two
references, on real thermal frames blurred by known random linear motions:

    training/.venv/bin/pip install scikit-image==0.26.0
    training/.venv/bin/python benchmarks/deblur_parity.py [--frames 20] [--json out/deblur-parity.json]

- OpenCV transcription: the same iteration, u <- u * (K' * (g / max(K * u, 1e-3))) from u = g,
  with `cv2.filter2D` (replicated edges, as ours) for both convolutions: the two must agree to
  float rounding on every pixel (max and mean |difference| in grey levels).
- scikit-image's `restoration.richardson_lucy` (its own start, u = 0.5, and 'same' zero-padded
  FFT convolutions; so the frame is edge-padded first and cropped after): a restoration of the
  same quality (PSNR against the sharp frame, ours vs skimage vs the blurred input).
The PSF is ours (a centred segment sampled every quarter pixel, splatted bilinearly), ported
below; the blurred input is rounded to 8 bits, as a camera delivers it.
"""
import argparse
import json
import random
import subprocess
import tempfile
from pathlib import Path

import cv2
import numpy as np
from skimage.restoration import richardson_lucy

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"
ITERATIONS = 10


def psf_kernel(dx, dy):
    """MotionPsf::linear as a (2R+1)^2 convolution kernel, centre at (R, R)."""
    samples = max(int(np.ceil(np.hypot(dx, dy) * 4.0)), 1)
    taps = {}
    for i in range(samples + 1):
        f = i / samples - 0.5
        x, y = f * dx, f * dy
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = x - x0, y - y0
        for (ox, oy, w) in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                            (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
            if w > 0:
                key = (int(x0) + ox, int(y0) + oy)
                taps[key] = np.float32(taps.get(key, np.float32(0)) + np.float32(w))
    r = max(max(abs(a), abs(b)) for a, b in taps)
    k = np.zeros((2 * r + 1, 2 * r + 1), np.float32)
    for (a, b), w in taps.items():
        k[r + b, r + a] = w
    return k / k.sum(dtype=np.float32)


def convolve(img, k):
    """Convolution with replicated edges (filter2D correlates: flip the kernel)."""
    return cv2.filter2D(img, cv2.CV_32F, cv2.flip(k, -1), borderType=cv2.BORDER_REPLICATE)


def correlate(img, k):
    return cv2.filter2D(img, cv2.CV_32F, k, borderType=cv2.BORDER_REPLICATE)


def rl_opencv(g, k, iterations):
    u = g.copy()
    for _ in range(iterations):
        u = u * correlate(g / np.maximum(convolve(u, k), 1e-3), k)
    return u


def psnr(a, b):
    mse = float(np.mean((a.astype(np.float64) - b) ** 2))
    return 10 * np.log10(255.0 ** 2 / max(mse, 1e-12))


def frames(shared, n, rng):
    videos = sorted((Path(shared) / "data" / "ir-drone" / "train").glob("*.mp4"))
    for video in rng.sample(videos, n):
        cap = cv2.VideoCapture(str(video))
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.set(cv2.CAP_PROP_POS_FRAMES, rng.randrange(max(count, 1)))
        ok, frame = cap.read()
        cap.release()
        if ok:
            yield video.stem, cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(ROOT.parent / "shared"))
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, sharp in frames(a.shared, a.frames, rng):
            length, angle = rng.uniform(3, 12), rng.uniform(0, np.pi)
            dx, dy = length * np.cos(angle), length * np.sin(angle)
            k = psf_kernel(dx, dy)
            blurred = np.clip(np.round(convolve(sharp, k)), 0, 255).astype(np.uint8)
            src, out = Path(tmp) / "in.png", Path(tmp) / "out.f32"
            cv2.imwrite(str(src), blurred)
            run = subprocess.run([str(BIN), "deblur", str(src), str(out), "--motion", f"{dx},{dy}",
                                  "--iterations", str(ITERATIONS)], check=True, capture_output=True, text=True)
            ms = json.loads(run.stdout)["ms"]
            ours = np.fromfile(out, np.float32).reshape(sharp.shape)
            g = blurred.astype(np.float32)
            ref = rl_opencv(g, k, ITERATIONS)
            pad = 4 * k.shape[0]
            padded = np.pad(g / 255.0, pad, mode="edge")
            sk = richardson_lucy(padded, k.astype(np.float64), num_iter=ITERATIONS, clip=False)
            sk = (sk[pad:-pad, pad:-pad] * 255.0).astype(np.float32)
            diff = np.abs(ours - ref)
            rows.append({"video": name, "motion": [round(dx, 2), round(dy, 2)], "ms": round(ms, 2),
                         "max_abs_diff_opencv": float(diff.max()), "mean_abs_diff_opencv": float(diff.mean()),
                         "psnr_blurred": psnr(blurred, sharp), "psnr_ours": psnr(np.clip(ours, 0, 255), sharp),
                         "psnr_skimage": psnr(np.clip(sk, 0, 255), sharp)})
            print(json.dumps(rows[-1]))

    def mean(key):
        return float(f"{np.mean([r[key] for r in rows]):.4g}")

    summary = {"frames": len(rows), "iterations": ITERATIONS,
               "max_abs_diff_opencv": float(f"{max(r['max_abs_diff_opencv'] for r in rows):.4g}"),
               "mean_abs_diff_opencv": mean("mean_abs_diff_opencv"),
               "psnr_blurred": mean("psnr_blurred"), "psnr_ours": mean("psnr_ours"),
               "psnr_skimage": mean("psnr_skimage"), "ms_median": float(np.median([r["ms"] for r in rows]))}
    print(json.dumps(summary, indent=1))
    if a.json:
        a.json.write_text(json.dumps({"summary": summary, "frames": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
