#!/usr/bin/env python3
"""Issue 12's hybrid deblurring (`[deblur] method = "richardson_lucy"`) against none, with
uavtrack's own tools on the val drone videos, as they are and with synthetic camera slews:

    training/.venv/bin/python benchmarks/deblur_val.py [--out out/deblur] [--split val]

- as is: `uavtrack eval detect` on the split's IR_DRONE videos, deblurring off and on;
- slewed: the same videos re-rendered as if the pan unit slewed: in every 50 frames, 15 frames
  move the camera by 6 px per frame (alternately right and left), and those frames carry the
  horizontal motion blur of that move (a 6-px box PSF: exposure = the frame interval); labels
  shifted alike; lossless FFV1. Deblurring must find those frames by their sharpness, estimate the
  move (ECC) and deconvolve.
Reports drone AP50/AP50-95/P/R/IoU, the share of frames flagged and restored, the deblurring
time per frame, and the tracking system's Anti-UAV score (MDTC, default config: `uavtrack track`
then `uavtrack eval antiuav`), as markdown. Needs numpy and OpenCV (training/.venv).
"""
import argparse
import json
import subprocess
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"
PERIOD, SLEW, SPEED = 50, 15, 6.0


def velocity(t):
    """Camera motion (px per frame, x) at frame t: SLEW frames of each PERIOD, alternating."""
    return (SPEED if (t // PERIOD) % 2 == 0 else -SPEED) if t % PERIOD < SLEW else 0.0


def frames_of(video, w, h):
    raw = subprocess.run(["ffmpeg", "-v", "error", "-i", str(video), "-f", "rawvideo", "-pix_fmt", "gray", "-"],
                         check=True, stdout=subprocess.PIPE).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, h, w)


def slewed(video, labels, dest):
    lab = json.loads(labels.read_text())
    w, h = lab["width"], lab["height"]
    out = dest / f"{video.stem}.mkv"
    kernel = np.array([[0.5, 1, 1, 1, 1, 1, 0.5]], np.float32) / SPEED  # a 6-px box, centred
    shifts, x = [], 0.0
    for t in range(len(lab["objects"])):
        x += velocity(t)
        shifts.append(x)
    if not out.exists():
        frames = frames_of(video, w, h)
        enc = subprocess.Popen(["ffmpeg", "-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "gray", "-s", f"{w}x{h}",
                                "-i", "-", "-c:v", "ffv1", "-pix_fmt", "gray", str(out)], stdin=subprocess.PIPE)
        for t, f in enumerate(frames):
            s = shifts[min(t, len(shifts) - 1)]
            m = np.float32([[1, 0, s], [0, 1, 0]])
            g = cv2.warpAffine(f.astype(np.float32), m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            if velocity(t):
                g = cv2.filter2D(g, -1, kernel, borderType=cv2.BORDER_REPLICATE)
            enc.stdin.write(np.clip(np.rint(g), 0, 255).astype(np.uint8).tobytes())
        enc.stdin.close()
        enc.wait()

    def moved(box, s):
        x0, x1 = max(0.0, box[0] + s), min(float(w), box[0] + box[2] + s)
        return [x0, box[1], x1 - x0, box[3]] if x1 - x0 >= 0.6 * box[2] else None

    objects = []
    for t, objs in enumerate(lab["objects"]):
        kept = []
        for o in objs:
            b = moved(o["box"], shifts[t])
            if b:
                kept.append({**o, "box": b})
        objects.append(kept)
    lab["objects"] = objects
    lab["video"] = out.name
    lab["gt_rect"] = [(o[0]["box"] if o else []) for o in objects]
    lab["exist"] = [int(bool(o)) for o in objects]
    (dest / f"{video.stem}.json").write_text(json.dumps(lab))
    return out


def evaluate(videos, labels, deblur, out):
    if not out.exists():
        args = [BIN, "eval", "detect", "--input", *videos, "--labels", labels, "--detector", "uavdet_ir", "--json",
                "--set", "onnx.intra_threads=1"]
        if deblur:
            args += ["--set", "deblur.method=richardson_lucy"]
        r = subprocess.run([str(a) for a in args], check=True, text=True, capture_output=True)
        out.write_text(r.stdout)
    return json.loads(out.read_text())


def track_acc(videos, gt, deblur, out):
    """MDTC (default config) with the bundled detector: the Anti-UAV ACC and SR over `videos`."""
    if not (out / "summary.json").exists():
        args = [BIN, "track", "--input", *videos, "--tracker", "mdtc", "--detector", "uavdet_ir", "--out", out,
                "--set", "onnx.intra_threads=1"]
        if deblur:
            args += ["--set", "deblur.method=richardson_lucy"]
        subprocess.run([str(x) for x in args], check=True, capture_output=True)
    r = json.loads(subprocess.run([str(BIN), "eval", "antiuav", "--pred", str(out), "--gt", str(gt), "--json"],
                                  check=True, text=True, capture_output=True).stdout)
    return r["overall"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", default="val")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "deblur")
    a = ap.parse_args()
    data = ROOT.parent / "shared" / "data" / "ir-drone" / a.split
    if not data.exists():
        data = Path("/work/shared/data/ir-drone") / a.split
    videos = sorted(data.glob("IR_DRONE_*.mp4"))
    slew_dir = a.out / "slewed"
    slew_dir.mkdir(parents=True, exist_ok=True)
    slews = [slewed(v, data / f"{v.stem}.json", slew_dir) for v in videos]
    gt = a.out / "gt"  # the drone videos' labels alone: eval antiuav scores every label file
    gt.mkdir(exist_ok=True)
    for v in videos:
        (gt / f"{v.stem}.json").write_text((data / f"{v.stem}.json").read_text())
    print(f"{len(videos)} {a.split} drone videos; deblurring = [deblur] method richardson_lucy (defaults otherwise)\n")
    print("| frames | deblurring | drone AP50 | AP50-95 | P | R | mean IoU | flagged | restored | ms per frame | MDTC ACC | SR |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, vids, labels, truth in (("as they are", videos, data, gt), ("slewed", slews, slew_dir, slew_dir)):
        for deblur in (False, True):
            tag = f"{name.split()[0]}-{'rl' if deblur else 'none'}"
            r = evaluate(vids, labels, deblur, a.out / f"{tag}.json")
            t = track_acc(vids, truth, deblur, a.out / f"track-{tag}")
            d = r["classes"]["drone"]
            s = r.get("deblur")
            extra = (f"{s['flagged'] / s['frames']:.1%} | {s['restored'] / s['frames']:.1%} | "
                     f"{1e3 * s['seconds'] / s['frames']:.2f}") if s else "- | - | -"
            print(f"| {name} | {'on' if deblur else 'off'} | {d['ap50']:.3f} | {d['ap50_95']:.3f} | {d['precision']:.3f} | "
                  f"{d['recall']:.3f} | {d['mean_iou']:.3f} | {extra} | {t['acc']:.3f} | {t['sr']:.3f} |")


if __name__ == "__main__":
    main()
