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

    training/.venv/bin/python benchmarks/gmc_parity.py [--method ecc|sparseOptFlow|orb|orb_adalam]
        [--warp euclidean|affine|homography] [--blur SIGMA] [--pairs 40] [--seed 0] [--json FILE]

For `orb` the reference is boxmot's ORB CMC, for `orb_adalam` DC-MOT's: OpenCV's ORB, kornia's
AdaLAM and findHomography (3 px); both at the working size ours uses (downscale 2).
Needs opencv-python-headless, numpy, torch and kornia (the training venv, training/README.md); reads
../shared/data/ir-drone/train.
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


def _orb_features(img):
    """boxmot's ORB CMC features: FAST (threshold 20) corners described by ORB_create()."""
    kp = cv2.FastFeatureDetector_create(threshold=20).detect(img, None)
    return cv2.ORB_create().compute(img, kp)


def _orb_pair(prev, curr, downscale):
    """Both frames downscaled (INTER_AREA) and their features, timed from after the resize:
    ((working shape, k1, d1, k2, d2) or None when either frame has fewer than 4, start time)."""
    h, w = prev.shape
    a = cv2.resize(prev, (w // downscale, h // downscale), interpolation=cv2.INTER_AREA)
    b = cv2.resize(curr, (w // downscale, h // downscale), interpolation=cv2.INTER_AREA)
    t = time.perf_counter()
    k1, d1 = _orb_features(a)
    k2, d2 = _orb_features(b)
    if d1 is None or d2 is None or len(k1) < 4 or len(k2) < 4:
        return None, t
    return (a.shape, k1, d1, k2, d2), t


def opencv_orb(prev, curr, downscale=2):
    """boxmot's `ORB` CMC (FAST 20, ORB descriptors, BFMatcher Hamming 2-NN, ratio 0.9, a
    quarter-frame gate, mean + 2.5 std, estimateAffinePartial2D with RANSAC), run at the working
    size ours uses (320x256 at downscale 2; boxmot's scale 0.15 would leave 48x38)."""
    feats, t = _orb_pair(prev, curr, downscale)
    if feats is None:
        return None, (time.perf_counter() - t) * 1e3
    shape, k1, d1, k2, d2 = feats
    knn = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(d1, d2, k=2)
    gate = 0.25 * np.array([shape[1], shape[0]])
    good, disp = [], []
    for pair in knn:
        if len(pair) != 2 or pair[0].distance >= 0.9 * pair[1].distance:
            continue
        d = np.array(k1[pair[0].queryIdx].pt) - np.array(k2[pair[0].trainIdx].pt)
        if np.all(np.abs(d) < gate):
            good.append(pair[0])
            disp.append(d)
    if len(good) < 4:
        return None, (time.perf_counter() - t) * 1e3
    disp = np.array(disp)
    keep = np.all((disp - disp.mean(0)) < 2.5 * (disp.std(0) + 1e-6), axis=1)
    good = [m for m, k in zip(good, keep) if k]
    if len(good) < 4:
        return None, (time.perf_counter() - t) * 1e3
    src = np.float32([k1[m.queryIdx].pt for m in good])
    dst = np.float32([k2[m.trainIdx].pt for m in good])
    m, _ = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC)
    ms = (time.perf_counter() - t) * 1e3
    if m is None:
        return None, ms
    return _to_full(m.astype(np.float64), downscale), ms


def opencv_orb_adalam(prev, curr, downscale=2):
    """DC-MOT's GMC: the same ORB features, matches filtered by AdaLAM (kornia's
    `match_adalam`, the reference implementation, on the Hamming distance matrix), then
    findHomography with RANSAC and a 3 px reprojection threshold; returns the 3x3 homography."""
    import kornia.feature as KF
    import torch

    feats, t = _orb_pair(prev, curr, downscale)
    if feats is None:
        return None, (time.perf_counter() - t) * 1e3
    shape, k1, d1, k2, d2 = feats
    bits = lambda d: torch.from_numpy(np.unpackbits(d, axis=1).astype(np.float32))
    b1, b2 = bits(d1), bits(d2)
    dm = torch.cdist(b1, b2, p=1)  # Hamming distance

    def lafs(kp):
        c = torch.tensor([k.pt for k in kp], dtype=torch.float32)[None]
        s = torch.tensor([k.size for k in kp], dtype=torch.float32)[None, :, None, None]
        o = torch.tensor([k.angle for k in kp], dtype=torch.float32)[None, :, None]
        return KF.laf_from_center_scale_ori(c, s, o)

    _, idx = KF.match_adalam(b1, b2, lafs(k1), lafs(k2), hw1=shape, hw2=shape, dm=dm)
    idx = idx.numpy()
    if len(idx) < 4:
        return None, (time.perf_counter() - t) * 1e3
    src = np.float32([k1[i].pt for i in idx[:, 0]])
    dst = np.float32([k2[j].pt for j in idx[:, 1]])
    hm, _ = cv2.findHomography(src, dst, cv2.RANSAC, 3.0)
    ms = (time.perf_counter() - t) * 1e3
    if hm is None:
        return None, ms
    scale = np.diag([downscale, downscale, 1.0])
    return scale @ hm @ np.linalg.inv(scale), ms


def _to_full(m, downscale):
    """A warp of images downscaled by cv2.resize (INTER_AREA, pixel centres at (k + 0.5)/s - 0.5)
    in full-resolution pixels."""
    s = np.diag([downscale, downscale, 1.0])
    o = np.array([[1, 0, (downscale - 1) / 2], [0, 1, (downscale - 1) / 2], [0, 0, 1]])
    full = o @ s @ np.vstack([m, [0, 0, 1]]) @ np.linalg.inv(s) @ np.linalg.inv(o)
    return full[:2]


OPENCV = {"ecc": opencv_ecc, "sparseOptFlow": opencv_sparse, "orb": opencv_orb, "orb_adalam": opencv_orb_adalam}
METHOD = "ecc"


def ours(prev_png, curr_png):
    out = subprocess.run([BIN, "gmc", "--method", METHOD, "--json", prev_png, curr_png],
                         check=True, capture_output=True, text=True).stdout
    r = json.loads(out)
    return (None if r["warp"] is None else np.array(r["warp"], dtype=np.float64)), r["ms"], r["rejected"]


def corner_error(m, truth, w, h):
    """Mean distance of the four frame corners mapped by two warps (2x3 affine or 3x3)."""
    corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], dtype=np.float64).T

    def mapped(x):
        x = np.vstack([x, [0, 0, 1]]) if x.shape == (2, 3) else x
        p = x @ corners
        return p[:2] / p[2]

    return float(np.mean(np.linalg.norm(mapped(m) - mapped(truth), axis=0)))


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
    ap.add_argument("--warp", choices=["euclidean", "affine", "homography"], default="euclidean",
                    help="the known warps: Euclidean (rotation <= 1 degree, shift <= 12 px), plus up to "
                         "1%% shear/scale (affine), plus perspective terms up to 2e-5 (homography)")
    ap.add_argument("--blur", type=float, default=0.0, help="Gaussian blur sigma (px) of the warped frame")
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
            truth = np.array([[c, -s, shift[0]], [s, c, shift[1]], [0, 0, 1]])
            if a.warp in ("affine", "homography"):
                truth[:2, :2] += rng.uniform(-0.01, 0.01, size=(2, 2))
            if a.warp == "homography":
                truth[2, :2] = rng.uniform(-2e-5, 2e-5, size=2)
            warped = cv2.warpPerspective(f0, truth, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            if a.blur > 0:
                warped = cv2.GaussianBlur(warped, (0, 0), a.blur)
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
        "warp": a.warp,
        "blur": a.blur,
    }
    print(json.dumps(result, indent=1))
    if a.json:
        a.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    sys.exit(main())
