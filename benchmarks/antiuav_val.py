#!/usr/bin/env python3
"""Anti-UAV figures of the single-target trackers on a val split (or train, for tuning).

Detections: `uavtrack simulate-detections` on the val labels (seeded), until the project's own
detector exists. Runs the detector-only baseline, MDTC with paper defaults and each variant of
the ablation, scores them with `uavtrack eval antiuav`, DRONE videos and the others (BIRD,
AIRPLANE, HELICOPTER: false alarms) separately, and prints markdown tables.

    python3 benchmarks/antiuav_val.py [--shared ../shared] [--seed 0] [--out out/bench-antiuav]
        [--data ir-drone|rgb-drone] [--split val|train] [--per-class N] [--videos LIST] [--detector SPEC | --dets DIR]

Without --detector, detections are simulated from the labels; with it (e.g. `uavdet_ir`, the
project's own model), `uavtrack detect` runs once and every variant replays its detections.

With --dets, every variant replays detections made beforehand (`uavtrack detect`'s output), e.g.
those of the cross-validation detector on the train videos it never saw (--videos names them):

    python3 benchmarks/antiuav_val.py --split train --videos benchmarks/results/fold0-held-out.txt \
        --dets training/runs/fold0/heldout-dets

Variants are compared on train (held-out detections, or `--split train --per-class 10`) and
reported on val, so the improvements are not tuned on the numbers they are reported with.
"""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "uavtrack"

# (label, tracker, config overlay or None, --set overrides). "paper" rows start from
# config/mdtc-paper.toml (the paper's exact MDTC); "(d) default" is config/default.toml as shipped.
PAPER = str(ROOT / "config" / "mdtc-paper.toml")
GATE = ["mdtc.motion_gate=2.0", "mdtc.switch_frames=3", "mdtc.max_predict_frames=30"]
EVIDENCE = ["mdtc.class_evidence=true", "mdtc.evidence_decay=0.9", "mdtc.evidence_thresh=3.0"]
VARIANTS = [
    ("(a) best detection >= theta_d", "best_detection", PAPER, []),
    ("(b) MDTC, paper", "mdtc", PAPER, []),
    ("paper + confirm 3", "mdtc", PAPER, ["mdtc.confirm_frames=3"]),
    ("paper + class veto 0.5", "mdtc", PAPER, ["mdtc.class_veto_iou=0.5"]),
    ("paper + coast 5", "mdtc", PAPER, ["mdtc.coast_frames=5"]),
    # (c) was chosen on train with the first detector (--split train --per-class 10).
    ("(c) paper + confirm 3 + veto + coast 5", "mdtc", PAPER,
     ["mdtc.confirm_frames=3", "mdtc.class_veto_iou=0.5", "mdtc.coast_frames=5"]),
    ("paper + motion gate", "mdtc", PAPER, GATE),
    ("paper + class evidence", "mdtc", PAPER, EVIDENCE),
    ("paper + gate + evidence", "mdtc", PAPER, GATE + EVIDENCE),
    ("paper + gate + evidence + coast 5", "mdtc", PAPER, GATE + EVIDENCE + ["mdtc.coast_frames=5"]),
    ("paper + gate + evidence (thresh 6)", "mdtc", PAPER, GATE + EVIDENCE + ["mdtc.evidence_thresh=6.0"]),
    ("paper + gate + evidence + veto", "mdtc", PAPER, GATE + EVIDENCE + ["mdtc.class_veto_iou=0.5"]),
    ("(d) default", "mdtc", None, []),
    # camera-motion compensation of the prediction (ECC or sparse flow between consecutive frames)
    ("default + gmc ecc", "mdtc", None, ['mdtc.gmc_method="ecc"']),
    ("default + gmc sparseOptFlow", "mdtc", None, ['mdtc.gmc_method="sparseOptFlow"']),
    # theta_d above the detector's F1 point: boxes between 0.25 and it must pass the motion
    # association and NCC verification instead of being trusted
    ("theta_d 0.35 (else default)", "mdtc", None, ["mdtc.det_thresh=0.35"]),
    ("theta_d 0.40 (else default)", "mdtc", None, ["mdtc.det_thresh=0.4"]),
    ("theta_d 0.45 (else default)", "mdtc", None, ["mdtc.det_thresh=0.45"]),
    ("theta_d 0.50 (else default)", "mdtc", None, ["mdtc.det_thresh=0.5"]),
    # the detector-only baseline at the same operating points (a fair comparison)
    ("detector-only theta_d 0.35", "best_detection", None, ["mdtc.det_thresh=0.35"]),
    ("detector-only theta_d 0.45", "best_detection", None, ["mdtc.det_thresh=0.45"]),
    # how much drone evidence a track needs before it is reported (false drones on distractor
    # videos against frames lost at a drone's start)
    ("evidence_thresh 4.5 (else default)", "mdtc", None, ["mdtc.evidence_thresh=4.5"]),
    ("evidence_thresh 6 (else default)", "mdtc", None, ["mdtc.evidence_thresh=6.0"]),
    ("evidence_decay 0.95 (else default)", "mdtc", None, ["mdtc.evidence_decay=0.95"]),
    ("confirm 2 (else default)", "mdtc", None, ["mdtc.confirm_frames=2"]),
]


def variant_args(config, sets):
    args = ["--config", config] if config else []
    for s in sets:
        args += ["--set", s]
    return args


DATASETS = ["ir-drone", "rgb-drone"]
KEYS = ["acc", "sa", "iou", "sr", "precision", "recall", "f1"]


def run(args, **kw):
    return subprocess.run(args, check=True, text=True, capture_output=True, **kw)


def subset_gt(val, names, dest):
    dest.mkdir(parents=True, exist_ok=True)
    for n in names:
        link = dest / f"{n}.json"
        if not link.exists():
            link.symlink_to(val / f"{n}.json")
    return dest


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.environ.get("UAVTRACK_SHARED", str(ROOT.parent / "shared")))
    ap.add_argument("--seed", default="0")
    ap.add_argument("--out", default=None)
    ap.add_argument("--threads", type=int, default=1, help="ONNX Runtime threads of the detector run")
    ap.add_argument("--data", default="ir-drone", choices=DATASETS, help="dataset under shared/data")
    ap.add_argument("--split", default="val", choices=["val", "train"])
    ap.add_argument("--per-class", type=int, default=0, help="first N videos per class (0 = all)")
    ap.add_argument("--videos", type=Path, help="file with the video names to use, one per line")
    ap.add_argument("--detector", default=None, help="run this detector instead of simulating")
    ap.add_argument("--dets", type=Path, help="replay these detections instead of simulating")
    ap.add_argument("--variants", default="", help="comma-separated labels (or their first word) to run")
    ap.add_argument("--json", type=Path, help="also write every score here")
    a = ap.parse_args()
    val = Path(a.shared) / "data" / a.data / a.split
    if a.detector and a.dets:
        ap.error("--detector and --dets exclude each other")
    source = (f"detector-{Path(a.detector).stem}" if a.detector
              else f"dets-{a.dets.name}" if a.dets else f"seed{a.seed}")
    prefix = "" if a.data == "ir-drone" else f"{a.data}-"
    out = Path(a.out or ROOT / "out" / f"bench-antiuav-{prefix}{a.split}-{source}")
    run(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    dets = a.dets or out / "dets"
    videos = sorted(p.stem for p in val.glob("*.mp4"))
    if a.videos:
        listed = set(a.videos.read_text().split())
        videos = [v for v in videos if v in listed]
    if a.per_class:
        by_class = {}
        for v in videos:
            by_class.setdefault(v.split("_")[1], []).append(v)
        videos = sorted(v for vs in by_class.values() for v in vs[: a.per_class])
    if a.detector and not (dets / "summary.json").exists():
        run([BIN, "detect", "--input", *[val / f"{v}.mp4" for v in videos],
             "--detector", a.detector, "--out", dets,
             "--set", f"onnx.intra_threads={a.threads}"])
    elif not a.detector and not a.dets:
        run([BIN, "simulate-detections", "--labels", val, "--out", dets, "--seed", a.seed])
    groups = {
        "DRONE": subset_gt(val, [v for v in videos if "_DRONE_" in v], out / "gt-drone"),
        "others": subset_gt(val, [v for v in videos if "_DRONE_" not in v], out / "gt-others"),
        "all": subset_gt(val, videos, out / "gt-all"),
    }
    rows, perf = [], []
    wanted = [w for w in a.variants.split(",") if w]
    for i, (label, tracker, config, sets) in enumerate(VARIANTS):
        if wanted and label.split()[0] not in wanted and label not in wanted:
            continue
        pred = out / f"v{i}"
        cmd = [BIN, "track", "--input", *[val / f"{v}.mp4" for v in videos], "--tracker", tracker,
               "--detector", f"replay:{dets}", "--out", pred, *variant_args(config, sets)]
        peak_kib = None
        if Path("/usr/bin/time").exists():
            # GNU time prints the peak resident set size (KiB) as the last stderr line.
            peak_kib = int(run(["/usr/bin/time", "-f", "%M", *cmd]).stderr.strip().splitlines()[-1])
        else:
            run(cmd)
        summary = json.loads((pred / "summary.json").read_text())
        frames = sum(s["frames"] for s in summary.values())
        secs = sum(s["seconds"] for s in summary.values())
        tr_us = sum(s["tracker_us_mean"] * s["frames"] for s in summary.values()) / frames
        perf.append((label, frames, frames / secs, tr_us, peak_kib))
        scores = {}
        for g, gt in groups.items():
            # eval needs a prediction for every gt sequence; the subsets point at the same files.
            r = json.loads(run([BIN, "eval", "antiuav", "--pred", pred, "--gt", gt, "--json"]).stdout)
            scores[g] = r["overall"]
        rows.append((label, " ".join(sets) or "-", scores))
    if a.json:
        a.json.write_text(json.dumps({label: sc for label, _, sc in rows}, indent=1))
    for g in groups:
        n = rows[0][2][g]["sequences"]
        print(f"\n### {g} ({n} videos)\n")
        print("| variant | overrides | " + " | ".join(k.upper() if k != "f1" else "F1" for k in KEYS) + " |")
        print("|---" * (len(KEYS) + 2) + "|")
        for label, sets, scores in rows:
            s = scores[g]
            cells = ["-" if s[k] is None else f"{s[k]:.3f}" for k in KEYS]
            print(f"| {label} | `{sets}` | " + " | ".join(cells) + " |")
    print(f"\n### speed (replayed detections, {a.split}: {len(videos)} videos, release build)\n")
    print("| variant | frames | pipeline fps (decode + track) | tracker us/frame | peak RSS MiB |")
    print("|---|---|---|---|---|")
    for label, frames, fps, tr_us, peak in perf:
        rss = "-" if peak is None else f"{peak / 1024:.0f}"
        print(f"| {label} | {frames} | {fps:.0f} | {tr_us:.1f} | {rss} |")


if __name__ == "__main__":
    sys.exit(main())
