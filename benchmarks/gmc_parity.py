#!/usr/bin/env python3
"""Camera-motion estimators against OpenCV and against known warps, on real thermal frames.

1. Synthetic: a real train frame warped by a random Euclidean transform (rotation <= 1 degree,
   shift <= 12 px; cv2.warpAffine, plus Gaussian noise sigma 2) is aligned to the original by
   `uavtrack gmc --method METHOD` and by OpenCV as the reference tracker calls it: for `ecc`
   findTransformECC with StrongSORT's settings (Euclidean, scale 0.1 with INTER_LINEAR, 100
   iterations, eps 1e-5, gaussFiltSize 1); for `sparseOptFlow` BoT-SORT's goodFeaturesToTrack +
   calcOpticalFlowPyrLK + estimateAffinePartial2D at downscale 2. Error = mean distance of the
   four frame corners mapped by the estimate and by the truth (px).
2. Real consecutive frames (the camera pans and tilts in many videos): the two estimates of the
   same pair are compared (mean corner distance between them), and each one's time.

    training/.venv/bin/python benchmarks/gmc_parity.py [--method ecc|sparseOptFlow] [--pairs 40] [--seed 0] [--json FILE]

Needs opencv-python-headless and numpy (training/requirements.txt); reads ../shared/data/ir-drone/train.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"


def opencv_ecc(prev, curr, scale=0.1):
    """StrongSORT's ECC (boxmot `ECC`): the warp from prev's pixels to curr's, full resolution."""
    a = cv2.resize(prev, (0, 0), fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
    b = cv2.resize(curr, (0, 0), fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
    warp = np.eye(2, 3, dtype=np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-5)
    t = time.perf_counter()
    try:
        _, warp = cv2.findTransformECC(a, b, warp, cv2.MOTION_EUCLIDEAN, criteria, None, 1)
    except cv2.error:
        return None, (time.perf_counter() - t) * 1e3
    ms = (time.perf_counter() - t) * 1e3
    warp[0, 2] /= scale
    warp[1, 2] /= scale
    return warp.astype(np.float64), ms


def opencv_sparse(prev, curr, downscale=2):
    """BoT-SORT's sparseOptFlow (`tracker/gmc.py`): downscale 2, goodFeaturesToTrack, pyramidal
    LK, estimateAffinePartial2D with RANSAC; the translation scaled back by the downscale."""
    h, w = prev.shape
    a = cv2.resize(prev, (w // downscale, h // downscale))
    b = cv2.resize(curr, (w // downscale, h // downscale))
    t = time.perf_counter()
    kp = cv2.goodFeaturesToTrack(a, mask=None, maxCorners=1000, qualityLevel=0.01, minDistance=1,
                                 blockSize=3, useHarrisDetector=False, k=0.04)
    if kp is None or len(kp) <= 4:
        return None, (time.perf_counter() - t) * 1e3
    nxt, st, _ = cv2.calcOpticalFlowPyrLK(a, b, kp, None)
    good = st.ravel() == 1
    if good.sum() <= 4:
        return None, (time.perf_counter() - t) * 1e3
    m, _ = cv2.estimateAffinePartial2D(kp[good], nxt[good], method=cv2.RANSAC)
    ms = (time.perf_counter() - t) * 1e3
    if m is None:
        return None, ms
    m[0, 2] *= downscale
    m[1, 2] *= downscale
    return m.astype(np.float64), ms


OPENCV = {"ecc": opencv_ecc, "sparseOptFlow": opencv_sparse}
METHOD = "ecc"


def ours(prev_png, curr_png):
    out = subprocess.run([BIN, "gmc", "--method", METHOD, "--json", prev_png, curr_png],
                         check=True, capture_output=True, text=True).stdout
    r = json.loads(out)
    return (None if r["warp"] is None else np.array(r["warp"], dtype=np.float64)), r["ms"], r["rejected"]


def corner_error(m, truth, w, h):
    corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], dtype=np.float64).T
    return float(np.mean(np.linalg.norm(m @ corners - truth @ corners, axis=0)))


def frames(video, idx):
    cap = cv2.VideoCapture(str(video))
    out = []
    for i in idx:
        cap.set(cv2.CAP_PROP_POS_FRAMES, i)
        ok, f = cap.read()
        if not ok:
            return None
        out.append(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
    return out


def summary(values):
    if not values:
        return None
    return {"mean": round(statistics.mean(values), 3), "median": round(statistics.median(values), 3),
            "p90": round(float(np.percentile(values, 90)), 3), "n": len(values)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--method", choices=sorted(OPENCV), default="ecc")
    a = ap.parse_args()
    global METHOD
    METHOD = a.method
    opencv = OPENCV[a.method]
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    rng = np.random.default_rng(a.seed)
    videos = sorted((Path(a.shared) / "data" / "ir-drone" / "train").glob("*.mp4"))
    picks = rng.choice(len(videos), size=a.pairs, replace=len(videos) < a.pairs)
    syn = {"ours": [], "opencv": [], "ours_ms": [], "opencv_ms": [], "ours_failed": 0, "opencv_failed": 0}
    real = {"between": [], "ours_ms": [], "opencv_ms": [], "ours_failed": 0, "opencv_failed": 0,
            "shift_px": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k, vi in enumerate(picks):
            video = videos[vi]
            n = int(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT))
            i = int(rng.integers(0, max(1, n - 2)))
            got = frames(video, [i, i + 1])
            if got is None:
                continue
            f0, f1 = got
            h, w = f0.shape
            # 1. a known warp of f0
            theta = np.deg2rad(rng.uniform(-1, 1))
            shift = rng.uniform(-12, 12, size=2)
            c, s = np.cos(theta), np.sin(theta)
            truth = np.array([[c, -s, shift[0]], [s, c, shift[1]]])
            warped = cv2.warpAffine(f0, truth, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            warped = np.clip(warped + rng.normal(0, 2, warped.shape), 0, 255).astype(np.uint8)
            p0, p1, pw = (f"{tmp}/{k}_{x}.png" for x in ("a", "b", "w"))
            cv2.imwrite(p0, f0)
            cv2.imwrite(p1, f1)
            cv2.imwrite(pw, warped)
            m, ms, _ = ours(p0, pw)
            syn["ours_ms"].append(ms)
            if m is None:
                syn["ours_failed"] += 1
            else:
                syn["ours"].append(corner_error(m, truth, w, h))
            m, ms = opencv(f0, warped)
            syn["opencv_ms"].append(ms)
            if m is None:
                syn["opencv_failed"] += 1
            else:
                syn["opencv"].append(corner_error(m, truth, w, h))
            # 2. the real consecutive pair
            mo, ms, _ = ours(p0, p1)
            real["ours_ms"].append(ms)
            mc, ms = opencv(f0, f1)
            real["opencv_ms"].append(ms)
            real["ours_failed"] += mo is None
            real["opencv_failed"] += mc is None
            if mo is not None and mc is not None:
                real["between"].append(corner_error(mo, mc, w, h))
                real["shift_px"].append(float(np.hypot(mc[0, 2], mc[1, 2])))
    result = {
        "synthetic_corner_error_px": {"ours": summary(syn["ours"]), "opencv": summary(syn["opencv"]),
                                      "ours_failed": syn["ours_failed"], "opencv_failed": syn["opencv_failed"]},
        "synthetic_ms": {"ours": summary(syn["ours_ms"]), "opencv": summary(syn["opencv_ms"])},
        "real_pairs_ours_vs_opencv_px": summary(real["between"]),
        "real_pairs_opencv_shift_px": summary(real["shift_px"]),
        "real_failed": {"ours": real["ours_failed"], "opencv": real["opencv_failed"]},
        "real_ms": {"ours": summary(real["ours_ms"]), "opencv": summary(real["opencv_ms"])},
        "pairs": a.pairs,
        "method": a.method,
    }
    print(json.dumps(result, indent=1))
    if a.json:
        a.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    sys.exit(main())
