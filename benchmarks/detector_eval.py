#!/usr/bin/env python3
"""The detector's figures with uavtrack's own tools, on every labelled frame of a val split.

    python3 benchmarks/detector_eval.py [--model models/uavdet_ir.onnx] [--out out/detector]
        [--parts eval,stills,negatives,camera,latency]
    python3 benchmarks/detector_eval.py --data rgb-drone --parts eval,stills,negatives,latency

`--data` (ir-drone, the default, or rgb-drone) picks the split and the default model
(uavdet_ir / uavdet_rgb); every video is decoded as the service does (colour kept for colour).

- eval: `uavtrack eval detect` on all 54 val videos at 320x256 (streams: the frame history on);
- stills: the same with `--stills` (every frame alone, as a folder of unrelated images);
- negatives: only the 31 BIRD/AIRPLANE/HELICOPTER videos: false drone boxes per 100 frames;
- camera: the 23 val drone videos upscaled to 640x512 (the other thermal camera's resolution;
  lossless FFV1, labels scaled) at input 640x512 and 320x256;
- latency: `uavtrack detect` on the first val drone video (ir-drone: IR_DRONE_022) at each size on one ONNX Runtime thread
  (median / p95 of the whole detector call, from summary.json).
Each part writes OUT/<part>*.json; the markdown summary goes to stdout.
"""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"
SIZES = ["160x128", "256x192", "320x256", "480x384", "640x512"]
MODELS = {"ir-drone": "uavdet_ir", "rgb-drone": "uavdet_rgb"}
LATENCY_VIDEO = {"ir-drone": "IR_DRONE_022.mp4"}


def run(args, **kw):
    return subprocess.run([str(a) for a in args], check=True, text=True, capture_output=True, **kw)


def eval_detect(inputs, labels, model, extra, out):
    if not out.exists():
        r = run([BIN, "eval", "detect", "--input", *inputs, "--labels", labels, "--detector", model, "--json",
                 "--set", "onnx.intra_threads=1", *extra])
        out.write_text(r.stdout)
    return json.loads(out.read_text())


def upscaled_val(val, dest):
    """val at 640x512: FFV1 videos and labels with boxes doubled."""
    dest.mkdir(parents=True, exist_ok=True)
    for mp4 in sorted(val.glob("IR_DRONE_*.mp4")):
        video = dest / f"{mp4.stem}.mkv"
        if not video.exists():
            run(["ffmpeg", "-v", "error", "-y", "-i", mp4, "-vf", "scale=640:512:flags=bicubic", "-c:v", "ffv1",
                 "-pix_fmt", "gray", video])
        lab = json.loads((val / f"{mp4.stem}.json").read_text())
        lab["objects"] = [[{**o, "box": [2 * v for v in o["box"]]} for o in objs] for objs in lab["objects"]]
        lab["gt_rect"] = [[2 * v for v in r] for r in lab["gt_rect"]]
        lab["width"], lab["height"] = 640, 512
        (dest / f"{mp4.stem}.json").write_text(json.dumps(lab))
    return dest


def row(name, r):
    d = r["classes"].get("drone", {})
    f = lambda k: "-" if d.get(k) is None else f"{d[k]:.3f}"  # noqa: E731
    per100 = 100 * d.get("false_positives", 0) / max(r["frames"], 1)
    return (f"| {name} | {r['frames']} | {f('ap50')} | {f('ap50_95')} | {f('precision')} | {f('recall')} | "
            f"{f('f1')} | {f('mean_iou')} | {per100:.2f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--data", default="ir-drone", choices=sorted(MODELS))
    ap.add_argument("--model", help="default: models/uavdet_ir.onnx (ir-drone) or models/uavdet_rgb.onnx")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "detector")
    ap.add_argument("--parts", default="eval,stills,negatives,camera,latency")
    a = ap.parse_args()
    parts = a.parts.split(",")
    val = Path(a.shared) / "data" / a.data / "val"
    a.model = a.model or str(ROOT / "models" / f"{MODELS[a.data]}.onnx")
    a.out.mkdir(parents=True, exist_ok=True)
    run(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    videos = sorted(val.glob("*.mp4"))
    rows = []
    if "eval" in parts:
        rows.append(("streams (history), 320x256", eval_detect(videos, val, a.model, [], a.out / "eval-320x256.json")))
    if "stills" in parts:
        rows.append(("stills, 320x256", eval_detect(videos, val, a.model, ["--stills"], a.out / "stills.json")))
    if "negatives" in parts:
        neg = [v for v in videos if "_DRONE_" not in v.name]
        rows.append(("videos without a drone", eval_detect(neg, val, a.model, [], a.out / "negatives.json")))
    if "camera" in parts and a.data == "ir-drone":
        # The drone videos only: the other camera is about finding drones (and 640x512 inputs
        # cost four times the compute).
        up = upscaled_val(val, a.out / "val640")
        ups = sorted(u for u in up.glob("*.mkv") if "_DRONE_" in u.name)
        for size in ["640x512", "320x256"]:
            r = eval_detect(ups, up, a.model, ["--size", size], a.out / f"camera-{size}.json")
            rows.append((f"val upscaled to 640x512, input {size}", r))
    print("| set | frames | drone AP50 | AP50-95 | P | R | F1 | mean IoU | false drones /100 frames |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, r in rows:
        print(row(name, r))
    if "latency" in parts:
        latency_video = val / LATENCY_VIDEO.get(a.data, next(v.name for v in videos if "_DRONE_" in v.name))
        print("\n| input | detector ms median | p95 | mean |\n|---|---|---|---|")
        for size in SIZES:
            d = a.out / f"latency-{size}"
            if not (d / "summary.json").exists():
                run([BIN, "detect", "--input", latency_video, "--detector", a.model, "--size", size,
                     "--out", d, "--set", "onnx.intra_threads=1"])
            s = next(iter(json.loads((d / "summary.json").read_text()).values()))
            print(f"| {size} | {s['detector_ms_median']:.2f} | {s['detector_ms_p95']:.2f} | {s['detector_ms_mean']:.2f} |")


if __name__ == "__main__":
    sys.exit(main())
