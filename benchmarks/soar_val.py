#!/usr/bin/env python3
"""SOAR's Table I on our data: MDTC with the detector at every fixed input size, the heuristic
policy and the two learned ones, each with its Anti-UAV scores, the detector compute (GFLOPs, from
the model card, scaled by input area) and the measured detector time, and the savings against
the largest fixed size.

    python3 benchmarks/soar_val.py --split val                 # report (MDTC, all val videos)
    python3 benchmarks/soar_val.py --split val --mot oada      # MOT: the multi-object val videos
    python3 benchmarks/soar_val.py --split train --per-class 5 # a quick look on train

Runs `uavtrack track` (release build, one ONNX Runtime thread, `--jobs` runs at once) over the
videos with the bundled detector and `uavtrack eval antiuav` on each result.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from antiuav_val import BIN, ROOT, run, subset_gt  # noqa: E402
from mot_irdrone import multi_object_videos, write_gt  # noqa: E402

SIZES = ["160x128", "256x192", "320x256"]
VARIANTS = [(f"fixed {s}", ["soar.policy=fixed", f"detector.input_size={s}"]) for s in SIZES] + [
    ("heuristic", ["soar.policy=heuristic"]),
    ("SOAR-conservative", ["soar.policy=learned", "soar.model=soar-conservative"]),
    ("SOAR-aggressive", ["soar.policy=learned", "soar.model=soar-aggressive"]),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--split", default="val", choices=["val", "train"])
    ap.add_argument("--per-class", type=int, default=0)
    ap.add_argument("--videos", type=Path, help="file with the video names to use, one per line")
    ap.add_argument("--detector", default="uavdet_ir")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--variants", default="", help="comma-separated labels to run (default all)")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--soar-sizes", nargs="+", help="soar.sizes of the adaptive variants (default: the config's)")
    ap.add_argument("--models-dir", help="onnx.models_dir for the learned variants (candidate policies)")
    ap.add_argument("--mot", metavar="TRACKER", help="a multi-object tracker on the multi-object videos "
                    "(MOTA, IDF1, HOTA against every labelled object) instead of MDTC on all videos")
    a = ap.parse_args()
    data = Path(a.shared) / "data" / "ir-drone" / a.split
    out = a.out or ROOT / "out" / (f"bench-soar-{a.split}" + (f"-{a.mot}" if a.mot else ""))
    run(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    videos = sorted(p.stem for p in data.glob("*.mp4"))
    if a.videos:
        listed = set(a.videos.read_text().split())
        videos = [v for v in videos if v in listed]
    if a.per_class:
        by = {}
        for v in videos:
            by.setdefault(v.split("_")[1], []).append(v)
        videos = sorted(v for vs in by.values() for v in vs[: a.per_class])
    if a.mot:
        videos = multi_object_videos(data)
        for n in videos:
            write_gt(data, n, out / "gt-mot")
    groups = {
        "DRONE": subset_gt(data, [v for v in videos if "_DRONE_" in v], out / "gt-drone"),
        "others": subset_gt(data, [v for v in videos if "_DRONE_" not in v], out / "gt-others"),
        "all": subset_gt(data, videos, out / "gt-all"),
    }
    wanted = [w for w in a.variants.split(",") if w]
    variants = [(l, s) for l, s in VARIANTS if not wanted or l in wanted]

    def one(variant):
        label, sets = variant
        if not label.startswith("fixed"):
            if a.soar_sizes:
                sets = [*sets, "soar.sizes=[" + ",".join(f'"{z}"' for z in a.soar_sizes) + "]"]
            if a.models_dir:
                sets = [*sets, f'onnx.models_dir="{a.models_dir}"']
        pred = out / label.replace(" ", "_")
        if not (pred / "summary.json").exists():
            sets = [x for s in [*sets, "onnx.intra_threads=1"] for x in ("--set", s)]
            run([BIN, "track", "--input", *[data / f"{v}.mp4" for v in videos], "--tracker", a.mot or "mdtc",
                 "--detector", a.detector, "--out", pred, *sets])
        summary = json.loads((pred / "summary.json").read_text())
        frames = sum(s["frames"] for s in summary.values())
        gflops = sum(s.get("detector_gflops", 0.0) for s in summary.values())
        ms = sum(s["detector_ms_mean"] * s["frames"] for s in summary.values())
        at = {}
        for s in summary.values():
            for k, n in s["frames_at_size"].items():
                at[k] = at.get(k, 0) + n
        if a.mot:
            scores = json.loads(run([BIN, "eval", "mot", "--pred", pred, "--gt", out / "gt-mot", "--preset",
                                     "plain", "--json"]).stdout)["combined"]
        else:
            scores = {g: json.loads(run([BIN, "eval", "antiuav", "--pred", pred, "--gt", gt, "--json"]).stdout)["overall"]
                      for g, gt in groups.items()}
        return label, {"frames": frames, "gflops": gflops, "detector_ms": ms, "frames_at_size": at, "scores": scores}

    with ThreadPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(one, variants))
    if a.json:
        a.json.write_text(json.dumps(dict(rows), indent=1))
    base = dict(rows).get(f"fixed {SIZES[-1]}")

    def cost_cells(r):
        """GFLOPs, detector time, each saved against the largest fixed size, and frames per size."""
        saved = lambda k: "-" if not base else f"{100 * (1 - r[k] / base[k]):.1f}%"  # noqa: E731
        share = " / ".join(f"{100 * r['frames_at_size'].get(z, 0) / r['frames']:.0f}%" for z in SIZES)
        return f"{r['gflops']:.1f} | {saved('gflops')} | {r['detector_ms'] / 1e3:.1f} s | {saved('detector_ms')} | {share} |"

    if a.mot:
        print(f"\n### {a.split}: the multi-object videos ({', '.join(videos)}), {rows[0][1]['frames']} frames, "
              f"{a.mot} (default config), detector {a.detector}\n")
        print("| variant | MOTA | IDF1 | HOTA | IDSW | GFLOPs | saved | detector ms | saved | frames per size "
              + " / ".join(SIZES) + " |")
        print("|---" * 10 + "|")
        for label, r in rows:
            s = r["scores"]
            print(f"| {label} | {100 * s['MOTA']:.1f} | {100 * s['IDF1']:.1f} | {100 * s['HOTA']:.1f} | {int(s['IDSW'])} | "
                  + cost_cells(r))
        return
    print(f"\n### {a.split}: {len(videos)} videos, {rows[0][1]['frames']} frames, MDTC (default config), "
          f"detector {a.detector}\n")
    print("| variant | ACC all | ACC drone | ACC others | SR all | IoU drone | GFLOPs | saved | detector ms | saved | frames per size "
          + " / ".join(SIZES) + " |")
    print("|---" * 11 + "|")
    for label, r in rows:
        s = r["scores"]
        f = lambda g, k: "-" if s[g][k] is None else f"{s[g][k]:.3f}"  # noqa: E731
        print(f"| {label} | {f('all', 'acc')} | {f('DRONE', 'acc')} | {f('others', 'acc')} | {f('all', 'sr')} | "
              f"{f('DRONE', 'iou')} | " + cost_cells(r))


if __name__ == "__main__":
    sys.exit(main())
