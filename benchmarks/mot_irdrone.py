#!/usr/bin/env python3
"""Every multi-object tracker on the multi-object thermal videos of ir-drone val, with our detector.

The videos with more than one labelled object (two drones: IR_DRONE_145; several birds:
IR_BIRD_027, _031, _038). Ground truth = every labelled object (all classes) with its id,
written as MOTChallenge gt; detections = `uavtrack detect --detector DETECTOR` once, replayed
into each tracker at its defaults; scores = `uavtrack eval mot --preset plain`.

    python3 benchmarks/mot_irdrone.py [--detector uavdet_ir] [--shared ../shared] [--out DIR] [--trackers A,B]
"""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"
TRACKERS = ["sort", "bytetrack", "ocsort", "botsort", "oada", "strongsort", "deepsort"]
# The reference defaults expect pedestrian-detector scores (0.5-1.0); our detector's operating
# point is 0.25 (its card), so each tracker also runs with its thresholds moved there.
AT_025 = {
    "sort": ["sort.det_thresh=0.25"],
    "ocsort": ["ocsort.det_thresh=0.25"],
    "strongsort": ["strongsort.min_conf=0.25"],
    "deepsort": ["deepsort.min_conf=0.25"],
    **{t: [f"{t}.track_high_thresh=0.25", f"{t}.new_track_thresh=0.3"]
       for t in ["bytetrack", "botsort", "oada"]},
}
GMC_ECC = 'botsort.gmc_method="ecc"'
GMC_NONE = 'botsort.gmc_method="none"'
REID = "botsort.with_reid=true"
EMBEDDER = 'appearance.embedder="uavemb_ir"'
METRICS = ["MOTA", "IDF1", "HOTA", "IDSW", "FP", "FN"]


def run(cmd):
    return subprocess.run([str(c) for c in cmd], check=True, text=True, capture_output=True)


def multi_object_videos(val):
    names = []
    for label in sorted(val.glob("*.json")):
        objects = json.loads(label.read_text()).get("objects")
        if objects and max(len(f) for f in objects) > 1:
            names.append(label.stem)
    return names


def write_gt(val, name, gt_root):
    objects = json.loads((val / f"{name}.json").read_text())["objects"]
    path = gt_root / name / "gt" / "gt.txt"
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [f"{t + 1},{o['id']},{o['box'][0]},{o['box'][1]},{o['box'][2]},{o['box'][3]},1,-1,-1,-1"
            for t, frame in enumerate(objects) for o in frame]
    path.write_text("\n".join(rows) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--detector", default="uavdet_ir")
    ap.add_argument("--out", default=str(ROOT / "out" / "mot-irdrone"))
    ap.add_argument("--trackers", default=",".join(TRACKERS),
                    help="comma-separated: only these trackers' rows")
    a = ap.parse_args()
    val = Path(a.shared) / "data" / "ir-drone" / "val"
    out = Path(a.out)
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    names = multi_object_videos(val)
    videos = [val / f"{n}.mp4" for n in names]
    for n in names:
        write_gt(val, n, out / "gt")
    dets = out / "dets"
    if not (dets / "summary.json").exists():
        run([BIN, "detect", "--input", *videos, "--detector", a.detector, "--out", dets])
    print(f"Videos: {', '.join(names)}; detector `{a.detector}`.\n")
    print("| tracker | settings | " + " | ".join(METRICS) + " | tracker us/frame |")
    print("|---" * (len(METRICS) + 3) + "|")
    runs = [(t, []) for t in TRACKERS] + [(t, AT_025[t]) for t in TRACKERS]
    # BoT-SORT without its camera-motion compensation (sparseOptFlow by default), with ECC
    # instead, and with appearance (the grey-patch embedder), at both operating points.
    for extra in ([GMC_NONE], [GMC_ECC], [REID], [GMC_NONE, REID]):
        runs += [("botsort", extra), ("botsort", AT_025["botsort"] + extra)]
    # StrongSORT without its ECC, and DeepSORT with it: the compensation measured both ways.
    runs += [("strongsort", AT_025["strongsort"] + ['strongsort.gmc_method="none"']),
             ("deepsort", AT_025["deepsort"] + ['deepsort.gmc_method="ecc"'])]
    # Appearance: OADA with GLOA's Re-ID stage, and every appearance tracker with our thermal
    # embedder instead of the grey patch.
    runs += [("oada", ["oada.with_reid=true"]), ("oada", ["oada.with_reid=true", EMBEDDER]),
             ("botsort", [REID, EMBEDDER]), ("botsort", AT_025["botsort"] + [REID, EMBEDDER]),
             ("strongsort", AT_025["strongsort"] + [EMBEDDER]),
             ("deepsort", AT_025["deepsort"] + [EMBEDDER])]
    # The feature-matching compensations (boxmot's ORB, DC-MOT's AdaLAM-filtered ORB): BoT-SORT
    # with each, DeepSORT with DC-MOT's, and OADA (which has none in GLOA) with each of the
    # four, alone and with its Re-ID stage.
    runs += [("botsort", AT_025["botsort"] + [f'botsort.gmc_method="{m}"']) for m in ("orb", "orb_adalam")]
    runs += [("deepsort", AT_025["deepsort"] + ['deepsort.gmc_method="orb_adalam"'])]
    runs += [("oada", [f'oada.gmc_method="{m}"']) for m in ("ecc", "sparseOptFlow", "orb", "orb_adalam")]
    runs += [("oada", ["oada.with_reid=true", 'oada.gmc_method="sparseOptFlow"'])]
    for i, (t, sets) in enumerate(runs):
        if t not in a.trackers.split(","):
            continue
        pred = out / f"{t}-{i}"
        cmd = [BIN, "track", "--input", *videos, "--tracker", t, "--detector", f"replay:{dets}",
               "--out", pred]
        for kv in sets:
            cmd += ["--set", kv]
        run(cmd)
        scores = json.loads(run([BIN, "eval", "mot", "--pred", pred, "--gt", out / "gt",
                                 "--preset", "plain", "--json"]).stdout)["combined"]
        summary = json.loads((pred / "summary.json").read_text())
        frames = sum(s["frames"] for s in summary.values())
        us = sum(s["tracker_us_mean"] * s["frames"] for s in summary.values()) / frames
        cells = [f"{100 * scores[m]:.1f}" if m in ("MOTA", "IDF1", "HOTA") else str(int(scores[m]))
                 for m in METRICS]
        settings = " ".join(sets) or "defaults"
        print(f"| {t} | `{settings}` | " + " | ".join(cells) + f" | {us:.1f} |")


if __name__ == "__main__":
    sys.exit(main())
