#!/usr/bin/env python3
"""Run the Python reference multi-object trackers on MOT15 public detections.

Creates its own virtualenv (benchmarks/.venv-mot by default) from requirements-mot.txt, re-runs
itself inside it, and runs every reference tracker on every sequence of the MOT15 data folder
(``$UAVTRACK_SHARED/data/mot/mot15``, default ``<repo>/../shared/data/mot/mot15``) with the
parameters of PARAMS below, the same values that mot_compare.py gives ``uavtrack track``.

Writes, under --out (default ``<repo>/out/mot-bench/reference``):
  REF/NAME.txt      MOTChallenge rows ``frame,id,x,y,w,h,1,-1,-1,-1`` (1-based frames and ids)
  REF/timing.json   per-frame update time (seconds around each update call only, time.perf_counter;
                    no file reading, no conversion of the input or output): mean and p99 per
                    sequence, over the six SORT-table sequences and over all sequences
  REF/params.json   our parameters and the keyword arguments the reference was built with
  references.json   package versions and notes of every reference that was run

Parameter mapping (our key -> reference argument). Our keys follow the issue: SORT and OC-SORT
use the authors' names, ByteTrack and BoT-SORT the Ultralytics names.

SORT (ours: sort.*; the published MOT15 run: max_age 1, min_hits 3, iou_threshold 0.3)
  ours              sort-original (sort-tracker-py)   sort-roboflow (trackers.SORTTracker)
  max_age           max_age                           lost_track_buffer (frame_rate=30 so it
                                                      is exactly max_age frames)
  min_hits          min_hits                          minimum_consecutive_frames
  iou_threshold     iou_threshold                     minimum_iou_threshold
  (all detections)  (no score threshold)              track_activation_threshold = 0
  (xysr Kalman)     (xysr Kalman)                     state_estimator_class = XCYCSRStateEstimator

ByteTrack (ours: bytetrack.*; the ByteTrack paper's MOT17 values)
  ours               bytetrack-cjm (cjm-byte-track)    bytetrack-roboflow (trackers.ByteTrackTracker)
  track_high_thresh  track_thresh                      high_conf_det_threshold
  track_low_thresh   (fixed 0.1 in the original)       detections <= it are dropped before update
  new_track_thresh   (track_thresh + 0.1, fixed)       track_activation_threshold
  match_thresh       match_thresh                      minimum_iou_threshold = 1 - match_thresh
  track_buffer       track_buffer, frame_rate = seq    lost_track_buffer = int(fps/30*track_buffer),
                                                       frame_rate = 30
  fuse_score=false   (the port has no score fusion)    (no score fusion)
  (second stage IoU 0.5, unconfirmed 0.7: fixed in the original; roboflow uses
   minimum_iou_threshold for both stages, has no unconfirmed stage, keeps xyxy Kalman)

OC-SORT (ours: ocsort.*; OC-SORT's MOT17 values)
  ours            ocsort-original (ocsort)             ocsort-roboflow (trackers.OCSORTTracker)
  det_thresh      det_thresh                           high_conf_det_threshold
  max_age         max_age                              lost_track_buffer (frame_rate = 30)
  min_hits        min_hits                             minimum_consecutive_frames
  iou_threshold   iou_threshold                        minimum_iou_threshold
  delta_t         delta_t                              delta_t
  inertia         inertia                              direction_consistency_weight
  asso_func=iou   asso_func="iou"                      (IoU)
  use_byte=false  use_byte=False                       (no BYTE stage)

BoT-SORT (ours: botsort.*; motion only: no images, so no camera motion compensation, no ReID)
  ours               botsort-roboflow (trackers.BoTSORTTracker)
  track_high_thresh  high_conf_det_threshold
  track_low_thresh   detections <= it dropped before update (the tracker also drops <= 0.1)
  new_track_thresh   track_activation_threshold
  match_thresh       minimum_iou_threshold_first_assoc = 1 - match_thresh
  (0.5 fixed)        minimum_iou_threshold_second_assoc = 0.5
  (0.7 fixed)        minimum_iou_threshold_unconfirmed_assoc = 1 - 0.7
  track_buffer       lost_track_buffer = int(fps/30*track_buffer), frame_rate = 30
  fuse_score=true    (score fusion in the first and unconfirmed stages)
  gmc_method=none    enable_cmc = False
  with_reid=false    (no appearance)

Not run: boxmot (requires torch and torchvision), bytetracker 0.3.2 (imports torch), ultralytics
(requires torch); GLOA/OADA has no reference implementation on PyPI.
"""

from __future__ import annotations

import argparse
import configparser
import functools
import hashlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
BENCH = REPO / "benchmarks"
REQUIREMENTS = BENCH / "requirements-mot.txt"
DEFAULT_VENV = BENCH / ".venv-mot"
VENV_STAMP = ".requirements.sha256"
# One BLAS thread: the trackers' matrices are tiny and our trackers are single-threaded.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

# The six sequences of the SORT README's MOT15 table, and the published numbers.
SORT_TABLE_SEQUENCES = [
    "TUD-Campus", "ETH-Sunnyday", "ETH-Pedcross2", "ADL-Rundle-8", "Venice-2", "KITTI-17",
]
PUBLISHED_SORT = {
    "TUD-Campus": {"MOTA": 62.7, "IDSW": 6, "FP": 15, "FN": 113},
    "ETH-Sunnyday": {"MOTA": 59.1, "IDSW": 22, "FP": 319, "FN": 418},
    "ETH-Pedcross2": {"MOTA": 45.4, "IDSW": 77, "FP": 330, "FN": 3014},
    "ADL-Rundle-8": {"MOTA": 28.6, "IDSW": 103, "FP": 959, "FN": 3781},
    "Venice-2": {"MOTA": 18.6, "IDSW": 57, "FP": 1650, "FN": 4109},
    "KITTI-17": {"MOTA": 60.2, "IDSW": 9, "FP": 38, "FN": 225},
    "overall": {"MOTA": 34.0, "IDSW": 274, "FP": 3311, "FN": 11660},
}

# Parameters in our key names (`uavtrack track --set TRACKER.KEY=VALUE`). One parameter set per
# tracker; a reference maps it to its own arguments in its builder below.
PARAMS: dict[str, dict[str, Any]] = {
    "sort": {"max_age": 1, "min_hits": 3, "iou_threshold": 0.3},
    "bytetrack": {
        "track_high_thresh": 0.6, "track_low_thresh": 0.1, "new_track_thresh": 0.7,
        "match_thresh": 0.8, "track_buffer": 30, "fuse_score": False,
    },
    "ocsort": {
        "det_thresh": 0.6, "max_age": 30, "min_hits": 3, "iou_threshold": 0.3,
        "delta_t": 3, "inertia": 0.2, "asso_func": "iou", "use_byte": False,
    },
    "botsort": {
        "track_high_thresh": 0.6, "track_low_thresh": 0.1, "new_track_thresh": 0.7,
        "match_thresh": 0.8, "track_buffer": 30, "fuse_score": True, "gmc_method": "none",
        "proximity_thresh": 0.5, "appearance_thresh": 0.25, "with_reid": False,
    },
}


# ---------------------------------------------------------------------------------------------
# Paths and the virtualenv


def default_shared() -> Path:
    return Path(os.environ.get("UAVTRACK_SHARED") or REPO.parent / "shared")


def default_data() -> Path:
    return default_shared() / "data" / "mot" / "mot15"


def default_out() -> Path:
    return REPO / "out" / "mot-bench"


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def running_in(venv: Path) -> bool:
    return Path(sys.prefix).resolve() == venv.resolve()


def requirements_hash() -> str:
    return hashlib.sha256(REQUIREMENTS.read_bytes()).hexdigest()


def ensure_venv(venv: Path) -> None:
    """Create the virtualenv and install the locked requirements unless already done."""
    stamp = venv / VENV_STAMP
    if stamp.is_file() and stamp.read_text().strip() == requirements_hash():
        return
    if not venv_python(venv).exists():
        print(f"creating virtualenv {venv}", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv_python(venv)), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    print(f"installing {REQUIREMENTS.name} into {venv}", file=sys.stderr)
    subprocess.run(pip + ["--no-deps", "-r", str(REQUIREMENTS)], check=True)
    stamp.write_text(requirements_hash() + "\n")


def reexec_in_venv(venv: Path, script: Path, argv: list[str]) -> None:
    """Make sure the virtualenv exists, then replace this process by the script run inside it."""
    ensure_venv(venv)
    env = {**os.environ, **SINGLE_THREAD_ENV}
    python = str(venv_python(venv))
    os.execve(python, [python, str(script), *argv], env)


# ---------------------------------------------------------------------------------------------
# MOTChallenge data


@dataclass
class Sequence:
    name: str
    path: Path
    length: int
    frame_rate: float
    width: int
    height: int
    # dets[f - 1]: (N, 5) array x1, y1, x2, y2, score of frame f.
    dets: list = field(repr=False, default_factory=list)


def read_seqinfo(path: Path) -> dict[str, str]:
    parser = configparser.ConfigParser()
    if not parser.read(path):
        raise FileNotFoundError(f"cannot read {path}")
    return dict(parser["Sequence"])


def load_detections(path: Path, length: int):
    """det.txt rows `frame,-1,x,y,w,h,score,...` -> per-frame (N, 5) arrays of x1, y1, x2, y2, score."""
    import numpy as np

    rows = np.loadtxt(path, delimiter=",", ndmin=2) if path.stat().st_size else np.empty((0, 7))
    per_frame = []
    frames = rows[:, 0].astype(int)
    for f in range(1, length + 1):
        r = rows[frames == f]
        dets = np.empty((len(r), 5))
        dets[:, 0:2] = r[:, 2:4]
        dets[:, 2:4] = r[:, 2:4] + r[:, 4:6]
        dets[:, 4] = r[:, 6]
        per_frame.append(dets)
    return per_frame


def load_sequence(path: Path) -> Sequence:
    info = read_seqinfo(path / "seqinfo.ini")
    length = int(info["seqlength"])
    return Sequence(
        name=path.name,
        path=path,
        length=length,
        frame_rate=float(info["framerate"]),
        width=int(info["imwidth"]),
        height=int(info["imheight"]),
        dets=load_detections(path / "det" / "det.txt", length),
    )


def discover_sequences(data: Path, names: list[str] | None) -> list[Path]:
    found = sorted(p for p in data.iterdir() if (p / "seqinfo.ini").is_file())
    if not found:
        raise FileNotFoundError(f"no MOTChallenge sequence (NAME/seqinfo.ini) in {data}")
    if names:
        by_name = {p.name: p for p in found}
        missing = [n for n in names if n not in by_name]
        if missing:
            raise FileNotFoundError(f"not in {data}: {', '.join(missing)}")
        found = [by_name[n] for n in names]
    return found


def write_mot(path: Path, rows: list[tuple]) -> None:
    with path.open("w") as f:
        for frame, tid, x, y, w, h in rows:
            f.write(f"{frame},{tid},{x:.3f},{y:.3f},{w:.3f},{h:.3f},1,-1,-1,-1\n")


# ---------------------------------------------------------------------------------------------
# Reference trackers. Each adapter: prepare(dets) builds the library's input (not timed);
# update(x) is the library's per-frame call (timed); tracks(out) -> [(id, x1, y1, x2, y2)].


def buffer_frames(track_buffer: int, frame_rate: float) -> int:
    """ByteTrack's lost-track buffer in frames: int(frame_rate / 30 * track_buffer)."""
    return int(frame_rate / 30.0 * track_buffer)


@functools.cache
def tensor_like_array():
    """An ndarray with `.numpy()`: `ocsort` 0.0.2 calls it on slices of its input (it expected
    torch tensors)."""
    import numpy as np

    class TensorLikeArray(np.ndarray):
        def numpy(self):
            return np.asarray(self)

    return TensorLikeArray


class SortOriginal:
    def __init__(self, p: dict, seq: Sequence):
        import sort_tracker.sort as sort

        sort.KalmanBoxTracker.count = 0  # ids are global in sort.py; restart per sequence
        self.kwargs = {k: p[k] for k in ("max_age", "min_hits", "iou_threshold")}
        self.t = sort.Sort(**self.kwargs)

    def prepare(self, dets):
        return dets

    def update(self, x):
        return self.t.update(x)

    def tracks(self, out):
        return [(int(r[-1]), r[0], r[1], r[2], r[3]) for r in out]


class OcsortOriginal:
    def __init__(self, p: dict, seq: Sequence):
        import ocsort

        self.kwargs = {
            "det_thresh": p["det_thresh"], "max_age": p["max_age"], "min_hits": p["min_hits"],
            "iou_threshold": p["iou_threshold"], "delta_t": p["delta_t"],
            "asso_func": p["asso_func"], "inertia": p["inertia"], "use_byte": p["use_byte"],
        }
        self.t = ocsort.OCSort(**self.kwargs)  # resets KalmanBoxTracker.count

    def prepare(self, dets):
        import numpy as np

        # Columns x1, y1, x2, y2, score, class. The packaging takes the momentum weight from the
        # last column (the original passes 5 columns, so that is the score there): put the score
        # in the class column too so the direction term is weighted by the score as originally.
        x = np.concatenate([dets, dets[:, 4:5]], axis=1)
        return x.view(tensor_like_array())

    def update(self, x):
        return self.t.update(x, None)

    def tracks(self, out):
        return [(int(r[4]), r[0], r[1], r[2], r[3]) for r in out]


class ByteTrackCjm:
    def __init__(self, p: dict, seq: Sequence):
        from cjm_byte_track.byte_tracker import BYTETracker

        if p["fuse_score"]:
            raise ValueError("cjm-byte-track has no score fusion: compare it with fuse_score false")
        fixed_low = abs(p["track_low_thresh"] - 0.1) < 1e-9
        fixed_new = abs(p["new_track_thresh"] - p["track_high_thresh"] - 0.1) < 1e-9
        if not (fixed_low and fixed_new):
            raise ValueError("the original ByteTrack fixes track_low_thresh 0.1, new = high + 0.1")
        self.kwargs = {
            "track_thresh": p["track_high_thresh"], "track_buffer": p["track_buffer"],
            "match_thresh": p["match_thresh"], "frame_rate": seq.frame_rate,
        }
        self.t = BYTETracker(**self.kwargs)  # resets BaseTrack._count
        self.size = (seq.height, seq.width)  # img_info == img_size: no rescaling

    def prepare(self, dets):
        return dets.copy()

    def update(self, x):
        return self.t.update(x, self.size, self.size)

    def tracks(self, out):
        rows = []
        for t in out:
            x1, y1, x2, y2 = t.tlbr
            rows.append((int(t.track_id), x1, y1, x2, y2))
        return rows


class Roboflow:
    """Common part of the trackers.* adapters: sv.Detections in, tracker_id >= 0 out."""

    low_thresh: float | None = None

    def prepare(self, dets):
        import supervision as sv

        if self.low_thresh is not None:
            dets = dets[dets[:, 4] > self.low_thresh]
        return sv.Detections(xyxy=dets[:, :4].copy(), confidence=dets[:, 4].copy())

    def update(self, x):
        return self.t.update(x)

    def tracks(self, out):
        if out.tracker_id is None:
            return []
        return [
            (int(tid) + 1, b[0], b[1], b[2], b[3])
            for b, tid in zip(out.xyxy, out.tracker_id, strict=True)
            if tid >= 0
        ]


class SortRoboflow(Roboflow):
    def __init__(self, p: dict, seq: Sequence):
        from trackers import SORTTracker
        from trackers.utils.state_representations import XCYCSRStateEstimator

        self.kwargs = {
            "lost_track_buffer": p["max_age"], "frame_rate": 30.0,
            "track_activation_threshold": 0.0, "minimum_consecutive_frames": p["min_hits"],
            "minimum_iou_threshold": p["iou_threshold"],
        }
        self.t = SORTTracker(**self.kwargs, state_estimator_class=XCYCSRStateEstimator)
        self.kwargs["state_estimator_class"] = "XCYCSRStateEstimator"


class ByteTrackRoboflow(Roboflow):
    def __init__(self, p: dict, seq: Sequence):
        from trackers import ByteTrackTracker

        self.low_thresh = p["track_low_thresh"]
        self.kwargs = {
            "lost_track_buffer": buffer_frames(p["track_buffer"], seq.frame_rate),
            "frame_rate": 30.0,
            "track_activation_threshold": p["new_track_thresh"],
            "minimum_consecutive_frames": 2,
            "minimum_iou_threshold": round(1.0 - p["match_thresh"], 9),
            "high_conf_det_threshold": p["track_high_thresh"],
        }
        self.t = ByteTrackTracker(**self.kwargs)


class OcsortRoboflow(Roboflow):
    def __init__(self, p: dict, seq: Sequence):
        from trackers import OCSORTTracker

        if p["asso_func"] != "iou" or p["use_byte"]:
            raise ValueError("trackers.OCSORTTracker: IoU association without BYTE only")
        self.kwargs = {
            "lost_track_buffer": p["max_age"], "frame_rate": 30.0,
            "minimum_consecutive_frames": p["min_hits"],
            "minimum_iou_threshold": p["iou_threshold"],
            "direction_consistency_weight": p["inertia"],
            "high_conf_det_threshold": p["det_thresh"], "delta_t": p["delta_t"],
        }
        self.t = OCSORTTracker(**self.kwargs)


class BotsortRoboflow(Roboflow):
    def __init__(self, p: dict, seq: Sequence):
        from trackers import BoTSORTTracker

        if p["gmc_method"] != "none" or p["with_reid"]:
            raise ValueError("no images here: gmc_method none and with_reid false only")
        self.low_thresh = p["track_low_thresh"]
        self.kwargs = {
            "lost_track_buffer": buffer_frames(p["track_buffer"], seq.frame_rate),
            "frame_rate": 30.0,
            "track_activation_threshold": p["new_track_thresh"],
            "minimum_consecutive_frames": 2,
            "minimum_iou_threshold_first_assoc": round(1.0 - p["match_thresh"], 9),
            "minimum_iou_threshold_second_assoc": 0.5,
            "minimum_iou_threshold_unconfirmed_assoc": 0.3,
            "high_conf_det_threshold": p["track_high_thresh"],
            "enable_cmc": False,
            "instant_first_frame_activation": True,
        }
        self.t = BoTSORTTracker(**self.kwargs)


@dataclass(frozen=True)
class Reference:
    name: str  # output folder name
    tracker: str  # our tracker it is compared with (and the PARAMS section)
    package: str  # PyPI distribution
    build: Callable[[dict, Sequence], Any]
    notes: str


REFERENCES = [
    Reference("sort-original", "sort", "sort-tracker-py", SortOriginal,
              "abewley/sort sort.py (lap.lapjv assignment)"),
    Reference("sort-roboflow", "sort", "trackers", SortRoboflow,
              "clean-room SORT; cumulative hits for min_hits; outputs detection boxes"),
    Reference("bytetrack-cjm", "bytetrack", "cjm-byte-track", ByteTrackCjm,
              "ifzhang/ByteTrack BYTETracker ported to numpy; no fuse_score; scipy assignment"),
    Reference("bytetrack-roboflow", "bytetrack", "trackers", ByteTrackRoboflow,
              "clean-room ByteTrack; one IoU threshold for both stages; xyxy Kalman"),
    Reference("ocsort-original", "ocsort", "ocsort", OcsortOriginal,
              "noahcao/OC-SORT tracker, packaged (input adapted, see prepare)"),
    Reference("ocsort-roboflow", "ocsort", "trackers", OcsortRoboflow, "clean-room OC-SORT"),
    Reference("botsort-roboflow", "botsort", "trackers", BotsortRoboflow,
              "clean-room BoT-SORT, CMC off, no ReID"),
]
REFERENCES_BY_NAME = {r.name: r for r in REFERENCES}


# ---------------------------------------------------------------------------------------------
# Running and timing


def run_sequence(ref: Reference, seq: Sequence) -> tuple[list[tuple], list[float], dict]:
    """Track one sequence: MOT rows, per-frame update seconds, and the reference's arguments."""
    adapter = ref.build(PARAMS[ref.tracker], seq)
    rows, times = [], []
    clock = time.perf_counter
    for frame in range(1, seq.length + 1):
        x = adapter.prepare(seq.dets[frame - 1])
        t0 = clock()
        out = adapter.update(x)
        times.append(clock() - t0)
        for tid, x1, y1, x2, y2 in adapter.tracks(out):
            rows.append((frame, tid, float(x1), float(y1), float(x2 - x1), float(y2 - y1)))
    return rows, times, adapter.kwargs


def time_stats(seconds: list[float]) -> dict:
    import numpy as np

    us = np.asarray(seconds) * 1e6
    return {
        "frames": int(us.size),
        "mean_us": float(us.mean()) if us.size else float("nan"),
        "p99_us": float(np.percentile(us, 99)) if us.size else float("nan"),
    }


def run_reference(ref: Reference, sequences: list[Sequence], out: Path, repeat: int) -> dict:
    """Run one reference on every sequence; write its outputs; return its timing summary."""
    folder = out / ref.name
    folder.mkdir(parents=True, exist_ok=True)
    per_seq, pooled, sort6, kwargs = {}, [], [], {}
    for seq in sequences:
        times = []
        for i in range(repeat):
            rows, t, kwargs[seq.name] = run_sequence(ref, seq)
            times += t
            if i == 0:
                write_mot(folder / f"{seq.name}.txt", rows)
        per_seq[seq.name] = time_stats(times)
        pooled += times
        if seq.name in SORT_TABLE_SEQUENCES:
            sort6 += times
        s = per_seq[seq.name]
        print(f"  {ref.name} {seq.name}: {len(rows)} boxes, update {s['mean_us']:.1f} us mean, "
              f"{s['p99_us']:.1f} us p99", file=sys.stderr)
    timing = {"all": time_stats(pooled), "sort6": time_stats(sort6), "sequences": per_seq,
              "repeat": repeat}
    write_json(folder / "timing.json", timing)
    write_json(folder / "params.json", {"ours": {ref.tracker: PARAMS[ref.tracker]},
                                        "reference_kwargs": kwargs})
    return timing


def write_json(path: Path, value: Any) -> None:
    path.write_text(json.dumps(value, indent=1, sort_keys=True) + "\n")


def package_version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "missing"


def write_manifest(out: Path, names: list[str], data: Path, sequences: list[Sequence]) -> None:
    """OUT/references.json: what ran (packages, versions, notes) and on what."""
    manifest = {
        r.name: {"tracker": r.tracker, "package": r.package,
                 "version": package_version(r.package), "notes": r.notes}
        for r in REFERENCES if r.name in names
    }
    manifest["_run"] = {"data": str(data), "sequences": [s.name for s in sequences],
                        "python": sys.version.split()[0], "numpy": package_version("numpy"),
                        "cpus": os.cpu_count(), "load_average": list(os.getloadavg())}
    write_json(out / "references.json", manifest)


# Reference switches with no key of ours: uavtrack's BoT-SORT has no embedder yet, so it is
# always without re-identification and has no ReID gates.
REFERENCE_ONLY_KEYS = {"botsort": {"with_reid", "proximity_thresh", "appearance_thresh"}}


def our_set_args(tracker: str) -> list[str]:
    """`--set` arguments that give `uavtrack track --tracker TRACKER` the PARAMS values."""
    args = []
    for key, value in PARAMS[tracker].items():
        if key in REFERENCE_ONLY_KEYS.get(tracker, ()):
            continue
        text = str(value).lower() if isinstance(value, bool) else str(value)
        args += ["--set", f"{tracker}.{key}={text}"]
    return args


# ---------------------------------------------------------------------------------------------
# Command line


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=default_data(),
                   help="folder of MOTChallenge sequences (default: %(default)s)")
    p.add_argument("--out", type=Path, default=default_out() / "reference",
                   help="output folder (default: %(default)s)")
    p.add_argument("--references", nargs="+", choices=list(REFERENCES_BY_NAME),
                   default=list(REFERENCES_BY_NAME), metavar="REF",
                   help=f"references to run (default: all: {' '.join(REFERENCES_BY_NAME)})")
    p.add_argument("--sequences", nargs="+", metavar="NAME", help="sequence names (default: all)")
    p.add_argument("--repeat", type=int, default=1,
                   help="runs per sequence; timings pool all runs (default: %(default)s)")
    p.add_argument("--venv", type=Path, default=DEFAULT_VENV, help="virtualenv (default: %(default)s)")
    p.add_argument("--setup-only", action="store_true", help="create the virtualenv and stop")
    a = p.parse_args(argv)
    if a.repeat < 1:
        p.error("--repeat must be at least 1")
    return a


def print_timing_table(results: dict[str, dict]) -> None:
    print("| reference | package | frames | update mean (us) | update p99 (us) |")
    print("|---|---|---:|---:|---:|")
    for name, timing in results.items():
        ref = REFERENCES_BY_NAME[name]
        t = timing["all"]
        print(f"| {name} | {ref.package} {package_version(ref.package)} | {t['frames']} "
              f"| {t['mean_us']:.1f} | {t['p99_us']:.1f} |")


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    if not running_in(args.venv):
        reexec_in_venv(args.venv, Path(__file__).resolve(), argv)
    if args.setup_only:
        ensure_venv(args.venv)
        print(f"virtualenv ready: {args.venv}", file=sys.stderr)
        return 0
    sequences = [load_sequence(p) for p in discover_sequences(args.data, args.sequences)]
    args.out.mkdir(parents=True, exist_ok=True)
    results = {}
    for name in args.references:
        print(f"running {name}", file=sys.stderr)
        results[name] = run_reference(REFERENCES_BY_NAME[name], sequences, args.out, args.repeat)
    write_manifest(args.out, list(results), args.data, sequences)
    print_timing_table(results)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except (OSError, ValueError, subprocess.CalledProcessError) as err:
        print(f"mot_reference.py: error: {err}", file=sys.stderr)
        sys.exit(1)
