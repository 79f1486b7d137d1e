#!/usr/bin/env python3
"""How much can a single-target tracker add to a detector? Oracle ceilings on the Anti-UAV score.

Reads the detections that `benchmarks/antiuav_val.py --detector ...` wrote (MOT text, one file
per video) and scores, with `uavtrack eval antiuav`, answers that no tracker can beat without
moving boxes:

- detector: the best drone box >= theta_d (row (a) of antiuav_val.py);
- oracle selection: in every frame with a drone, the drone-class candidate (score >= the candidate
  floor) that overlaps the label most, and absent in frames without one: the best any choice
  among the detector's boxes can do (association, gating, evidence, coasting all choose);
- oracle selection + smoothed size: the same boxes with their width and height replaced by the
  label's plus the video's mean size error: what perfect temporal smoothing of the size could add
  (the per-video bias stays, since no tracker can see the labelling convention).

    python3 benchmarks/antiuav_ceiling.py --dets out/bench-antiuav-val-detector-uavdet_ir/dets
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from antiuav_val import subset_gt
from spliced import iou

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"
DRONE = 0


def read_dets(path):
    """frame index (0-based) -> [(score, class, [x, y, w, h])]."""
    by_frame = {}
    for line in path.read_text().splitlines():
        p = line.split(",")
        by_frame.setdefault(int(p[0]) - 1, []).append((float(p[6]), int(p[7]), [float(v) for v in p[2:6]]))
    return by_frame


def answers(dets, gt, theta, floor):
    """The three rows' per-frame answers ([] = absent) for one video."""
    detector, selected = [], []
    for t, (exists, rect) in enumerate(zip(gt["exist"], gt["gt_rect"])):
        drones = [d for d in dets.get(t, []) if d[1] == DRONE and d[0] >= floor]
        confident = [d for d in drones if d[0] >= theta]
        detector.append(max(confident, key=lambda d: d[0])[2] if confident else [])
        if exists and drones:
            selected.append(max(drones, key=lambda d: iou(d[2], rect))[2])
        else:
            selected.append([])
    matched = [(b, r) for b, r, e in zip(selected, gt["gt_rect"], gt["exist"]) if e and b and iou(b, r) > 0.3]
    dw = sum(b[2] - r[2] for b, r in matched) / len(matched) if matched else 0.0
    dh = sum(b[3] - r[3] for b, r in matched) / len(matched) if matched else 0.0
    smoothed = []
    for b, r, e in zip(selected, gt["gt_rect"], gt["exist"]):
        if e and b and iou(b, r) > 0.3:
            cx, cy = b[0] + b[2] / 2, b[1] + b[3] / 2
            w, h = max(1.0, r[2] + dw), max(1.0, r[3] + dh)
            smoothed.append([cx - w / 2, cy - h / 2, w, h])
        else:
            smoothed.append(b)
    return {"detector": detector, "oracle selection": selected, "oracle selection + smoothed size": smoothed}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--split", default="val", choices=["val", "train"])
    ap.add_argument("--dets", type=Path, required=True, help="MOT detections, NAME.txt per video")
    ap.add_argument("--theta", type=float, default=0.25, help="mdtc.det_thresh")
    ap.add_argument("--floor", type=float, default=0.05, help="mdtc.candidate_min_score")
    a = ap.parse_args()
    labels = Path(a.shared) / "data" / "ir-drone" / a.split
    videos = sorted(p.stem for p in a.dets.glob("*.txt") if (labels / f"{p.stem}.json").exists())
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for v in videos:
            gt = json.loads((labels / f"{v}.json").read_text())
            for name, res in answers(read_dets(a.dets / f"{v}.txt"), gt, a.theta, a.floor).items():
                d = tmp / name.replace(" ", "_").replace("+", "p")
                d.mkdir(exist_ok=True)
                (d / f"{v}.json").write_text(json.dumps({"res": res}))
        groups = {"DRONE": [v for v in videos if "_DRONE_" in v], "all": videos}
        for g, names in groups.items():
            gt_dir = subset_gt(labels, names, tmp / f"gt-{g}")
            for name in ["detector", "oracle selection", "oracle selection + smoothed size"]:
                pred = tmp / name.replace(" ", "_").replace("+", "p")
                out = subprocess.run([BIN, "eval", "antiuav", "--pred", pred, "--gt", gt_dir, "--json"],
                                     check=True, capture_output=True, text=True).stdout
                rows.setdefault(name, {})[g] = json.loads(out)["overall"]
    print(f"# Anti-UAV ceilings on {a.split} ({len(videos)} videos), detections {a.dets}\n")
    print("| answer | ACC drone videos | IoU drone videos | ACC all | gain over detector (drone / all) |")
    print("|---|---|---|---|---|")
    base = rows["detector"]
    for name, r in rows.items():
        gain = f"{r['DRONE']['acc'] - base['DRONE']['acc']:+.3f} / {r['all']['acc'] - base['all']['acc']:+.3f}"
        print(f"| {name} | {r['DRONE']['acc']:.3f} | {r['DRONE']['iou']:.3f} | {r['all']['acc']:.3f} | {gain} |")


if __name__ == "__main__":
    sys.exit(main())
