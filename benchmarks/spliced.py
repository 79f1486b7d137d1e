#!/usr/bin/env python3
"""Spliced drone <-> distractor sequences: how fast a single-target tracker says "absent" when the
drone is gone, and how fast it finds the drone again.

From one split of ../shared/data/ir-drone (or --data rgb-drone), each DRONE video is paired with a BIRD / AIRPLANE /
HELICOPTER video (in name order, round robin) and two sequences are cut (lossless FFV1, grey; colour for RGB data):
- `D2O_<drone>_<other>`: the second half of the drone video, then the first half of the other;
- `O2D_<other>_<drone>`: the second half of the other video, then the first half of the drone's.
Labels (`exist`, `gt_rect`, `objects`) are spliced the same way, so `uavtrack eval antiuav` and
`eval detect` read them.

The detector runs once over all splices (`uavtrack detect`); each tracker variant replays it.
Per variant (frames counted from the cut):
- D2O: frames until the first "absent" (a tracker that never says absent counts the whole second
  part), and the share of second-part frames that carry a box;
- O2D: frames from the drone's first labelled frame until a reported box overlaps it (IoU > 0);
  never = the rest of the sequence.

    python3 benchmarks/spliced.py --detector uavdet_ir [--split val] [--variants default,paper]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from antiuav_val import DATASETS, VARIANTS, run, variant_args  # noqa: E402


def half(lab, first):
    n = lab["frames"]
    return (0, n // 2) if first else (n // 2, n)


def splice(src, a, b, out, pix_fmt):
    """Second half of `a` then first half of `b` as out/NAME.mkv + NAME.json; returns the cut."""
    la = json.loads((src / f"{a}.json").read_text())
    lb = json.loads((src / f"{b}.json").read_text())
    a0, a1 = half(la, first=False)
    b0, b1 = half(lb, first=True)
    name = f"{'D2O' if '_DRONE_' in a else 'O2D'}_{a}_{b}"
    video = out / f"{name}.mkv"
    if not video.exists():
        graph = (f"[0:v]trim=start_frame={a0}:end_frame={a1},setpts=PTS-STARTPTS[a];"
                 f"[1:v]trim=start_frame={b0}:end_frame={b1},setpts=PTS-STARTPTS[b];"
                 "[a][b]concat=n=2:v=1[v]")
        run(["ffmpeg", "-v", "error", "-y", "-i", src / f"{a}.mp4", "-i", src / f"{b}.mp4",
             "-filter_complex", graph, "-map", "[v]", "-c:v", "ffv1", "-pix_fmt", pix_fmt, video])
    lab = {"width": la["width"], "height": la["height"], "fps": la["fps"], "frames": (a1 - a0) + (b1 - b0)}
    for key in ("exist", "gt_rect", "objects"):
        lab[key] = la[key][a0:a1] + lb[key][b0:b1]
    (out / f"{name}.json").write_text(json.dumps(lab))
    return name, a1 - a0


def iou(p, g):
    if not p or not g or len(g) < 4 or g[2] <= 0:
        return 0.0
    ix = max(0.0, min(p[0] + p[2], g[0] + g[2]) - max(p[0], g[0]))
    iy = max(0.0, min(p[1] + p[3], g[1] + g[3]) - max(p[1], g[1]))
    inter = ix * iy
    return inter / (p[2] * p[3] + g[2] * g[3] - inter + 1e-9)


def stats(values):
    if not values:
        return {"mean": None, "median": None, "max": None, "n": 0}
    return {"mean": round(statistics.mean(values), 2), "median": statistics.median(values),
            "max": max(values), "n": len(values)}


def score(pred_dir, seqs, data):
    until_absent, false_share, until_found = [], [], []
    for name, cut in seqs:
        res = json.loads((pred_dir / f"{name}.json").read_text())["res"]
        lab = json.loads((data / f"{name}.json").read_text())
        n = min(len(res), lab["frames"])
        if name.startswith("D2O"):
            after = range(cut, n)
            first_absent = next((t for t in after if not res[t]), n)
            until_absent.append(first_absent - cut)
            false_share.append(sum(1 for t in after if res[t]) / max(1, len(after)))
        else:
            appear = next((t for t in range(cut, n) if lab["exist"][t]), None)
            if appear is None:
                continue
            found = next((t for t in range(appear, n) if iou(res[t], lab["gt_rect"][t]) > 0), n)
            until_found.append(found - appear)
    return {"frames_until_absent": stats(until_absent),
            "false_box_share_after_switch": round(statistics.mean(false_share), 4) if false_share else None,
            "frames_until_drone_reported": stats(until_found)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--data", default="ir-drone", choices=DATASETS, help="dataset under shared/data")
    ap.add_argument("--split", default="val", choices=["val", "train"])
    ap.add_argument("--detector", required=True)
    ap.add_argument("--per-class", type=int, default=0, help="first N drone videos (0 = all)")
    ap.add_argument("--variants", default="", help="comma-separated labels' first words, e.g. (a),(b),default")
    ap.add_argument("--out", default=None)
    ap.add_argument("--threads", type=int, default=1, help="ONNX Runtime threads of the detector run")
    ap.add_argument("--json", type=Path, help="also write the results here")
    a = ap.parse_args()
    src = Path(a.shared) / "data" / a.data / a.split
    prefix = "" if a.data == "ir-drone" else f"{a.data}-"
    out = Path(a.out or ROOT / "out" / f"bench-spliced-{prefix}{a.split}-{Path(a.detector).stem}")
    # The sources are 4:2:0; keeping it keeps the splice lossless against the decoded source.
    pix_fmt = "gray" if a.data == "ir-drone" else "yuv420p"
    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    run(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    names = sorted(p.stem for p in src.glob("*.mp4"))
    drones = [n for n in names if "_DRONE_" in n]
    others = [n for n in names if "_DRONE_" not in n]
    if a.per_class:
        drones = drones[: a.per_class]
    seqs = []
    for i, d in enumerate(drones):
        o = others[i % len(others)]
        seqs.append(splice(src, d, o, data, pix_fmt))
        seqs.append(splice(src, o, d, data, pix_fmt))
    dets = out / "dets"
    if not (dets / "summary.json").exists():
        run([BIN, "detect", "--input", *[data / f"{n}.mkv" for n, _ in seqs], "--detector", a.detector,
             "--out", dets, "--set", f"onnx.intra_threads={a.threads}"])
    wanted = [w for w in a.variants.split(",") if w]
    results = {}
    for i, (label, tracker, config, sets) in enumerate(VARIANTS):
        if wanted and label.split()[0] not in wanted and label not in wanted:
            continue
        pred = out / f"v{i}"
        cmd = [BIN, "track", "--input", *[data / f"{n}.mkv" for n, _ in seqs], "--tracker", tracker,
               "--detector", f"replay:{dets}", "--out", pred, *variant_args(config, sets)]
        run(cmd)
        results[label] = score(pred, seqs, data)
    print(f"\n### spliced {a.data} {a.split} ({len(seqs)} sequences, detector {a.detector})\n")
    print("| variant | to absent: mean | median | max | false-box share after switch "
          "| drone reported after: mean | median | max |")
    print("|---|---|---|---|---|---|---|---|")
    for label, r in results.items():
        ua, uf = r["frames_until_absent"], r["frames_until_drone_reported"]
        print(f"| {label} | {ua['mean']} | {ua['median']} | {ua['max']} | "
              f"{r['false_box_share_after_switch']:.3f} | {uf['mean']} | {uf['median']} | {uf['max']} |")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    sys.exit(main())
