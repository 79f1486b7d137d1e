"""Hard negatives from unseen-video detections: the drone boxes a cross-validation detector
reports on train videos it never saw where no object is labelled (clutter, cloud edges, hot
spots). A model cannot find these on its own training videos, which it fits (in-sample
precision 0.997), so they come from the folds' held-out detections.

    .venv/bin/python mine_negatives.py runs/fold0/heldout-dets-raw runs/fold1/heldout-dets-raw \
        --labels ../../shared/data/ir-drone/train --out hard_negatives.json

Writes [{"video", "t", "box": [x, y, w, h], "score"}] for every drone box >= --conf whose IoU
with every labelled object of its frame is below --iou. `train.py --hard FILE --p-hard P` then
centres that share of its crops on one of them.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np

from fit_box_bias import iou


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dets", type=Path, nargs="+", help="uavtrack detect output folders")
    ap.add_argument("--labels", type=Path, required=True)
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.1)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    found, per_class = [], Counter()
    for d in a.dets:
        for f in sorted(d.glob("IR_*.txt")):
            lab = json.loads((a.labels / f"{f.stem}.json").read_text())
            for line in f.read_text().splitlines():
                p = line.split(",")
                if int(p[7]) != 0 or float(p[6]) < a.conf:
                    continue
                t = int(p[0]) - 1
                if t >= lab["frames"]:
                    continue
                box = np.array([[float(v) for v in p[2:6]]])
                objs = np.array([o["box"] for o in lab["objects"][t]], float).reshape(-1, 4)
                if len(objs) and iou(np.repeat(box, len(objs), 0), objs).max() >= a.iou:
                    continue
                found.append({"video": f.stem, "t": t, "box": [round(v, 2) for v in box[0]],
                              "score": float(p[6])})
                per_class[lab["class"]] += 1
    a.out.write_text(json.dumps(found))
    print(f"{len(found)} hard negatives in {len({h['video'] for h in found})} videos; by video class: "
          f"{dict(per_class)}")


if __name__ == "__main__":
    main()
