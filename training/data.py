"""Data: decode the IR videos with ffmpeg, cache every labelled frame, build temporal stacks, augment.

Datasets (`DATASETS`): `ir-drone` (thermal, 320x256) and `rgb-drone` (visible light, 640x512,
cached at half size: its drones are then about as many pixels as the thermal ones, and the model
runs at 320x256 as the thermal one does). Layout of ../shared/data/<dataset> (see its README.md):
`train/` and `val/`, each `NAME.mp4` beside `NAME.json` whose `objects[t]` lists
`{id, cls, box: [x, y, w, h]}` in 0-based pixels.

Both are cached grey (ffmpeg's luma): the RGB model takes the same temporal grey stack as the
thermal one, so the pipeline's frame history, the NCC verification and every tracker serve both.
`rgb-drone-colour` (`COLOUR`) caches the visible-light videos in colour at half size instead: a
model trained on it sees one RGB frame (card `history = 0`), no temporal stack.

Cache (git-ignored) under training/.cache/<split>_all/ (ir-drone) or .cache/<dataset>/<split>_all/:
  frames.npy   uint8 [N, H, W] ([N, H, W, 3] RGB for a `COLOUR` dataset) every labelled frame of every video, videos back to back, at the
               dataset's cache size (boxes scaled alike)
  shifts.npy   float32 [N, 3] (dx, dy, response): phase-correlation translation that maps frame
               t-1 of the same video onto frame t (0 at a video's first frame)
  meta.json    {"items": [[video, t], ...], "boxes": [[[cls, x, y, w, h], ...], ...],
                "videos": [[name, class, start, n], ...]}

Temporal input (model card `history = 2`): the detector sees the frame and the two frames before it,
stacked as channels [t, t-1, t-2]. Where a frame has no history (a stream's first frames, a still
image) the missing frames are copies of the oldest frame available, so a still image is [t, t, t].
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np

CLASSES = ["drone", "bird", "airplane", "helicopter"]
CLASS_INDEX = {c.upper(): i for i, c in enumerate(CLASSES)}
HISTORY = 2  # previous frames in the input stack

HERE = Path(__file__).resolve().parent
SHARED = Path(os.environ.get("UAVTRACK_SHARED", HERE.parent.parent / "shared"))
if not SHARED.exists():  # worktrees live at /work/wt/NAME, shared/ at /work/shared
    SHARED = Path("/work/shared")
# name -> the size frames are cached (and the model trained) at
DATASETS = {"ir-drone": (320, 256), "rgb-drone": (320, 256), "rgb-drone-480": (480, 384),
            "rgb-drone-colour": (320, 256)}
# a dataset cached at another size or format than its source's usual one -> its folder under ../shared/data
SOURCES = {"rgb-drone-480": "rgb-drone", "rgb-drone-colour": "rgb-drone"}
# datasets cached in colour: one RGB frame per sample, no frame history
COLOUR = {"rgb-drone-colour"}
DEFAULT_DATASET = "ir-drone"
CACHE = HERE / ".cache"


def source(dataset: str) -> str:
    """The ../shared/data folder a dataset is cached from."""
    return SOURCES.get(dataset, dataset)


def data_dir(dataset: str) -> Path:
    return SHARED / "data" / source(dataset)


def decode_frames(path: Path, width: int, height: int, colour: bool = False) -> np.ndarray:
    """All frames of a video as uint8 [T, H, W] (ffmpeg, grey) or [T, H, W, 3] (`colour`: RGB),
    resized (area) to width x height."""
    raw = subprocess.run(
        ["ffmpeg", "-v", "error", "-i", str(path), "-vf", f"scale={width}:{height}:flags=area",
         "-f", "rawvideo", "-pix_fmt", "rgb24" if colour else "gray", "-"],
        check=True, stdout=subprocess.PIPE,
    ).stdout
    shape = (height, width, 3) if colour else (height, width)
    size = int(np.prod(shape))
    n = len(raw) // size
    return np.frombuffer(raw[: n * size], np.uint8).reshape(n, *shape)


def split_names(data: Path, split: str) -> list[str]:
    return json.loads((data / "splits.json").read_text())[split]


def translation(prev: np.ndarray, cur: np.ndarray, window=None) -> tuple[float, float, float]:
    """Global translation (dx, dy) that maps `prev` onto `cur`, by phase correlation, and its response."""
    import cv2

    if window is None:
        window = cv2.createHanningWindow(cur.shape[::-1], cv2.CV_32F)
    (dx, dy), resp = cv2.phaseCorrelate(prev.astype(np.float32), cur.astype(np.float32), window)
    return float(dx), float(dy), float(resp)


def cache_dir(dataset: str, split: str) -> Path:
    return CACHE / f"{split}_all" if dataset == "ir-drone" else CACHE / dataset / f"{split}_all"


def build_cache(split: str, dataset: str = DEFAULT_DATASET) -> Path:
    import cv2

    out = cache_dir(dataset, split)
    if (out / "meta.json").exists():
        return out
    out.mkdir(parents=True, exist_ok=True)
    data = data_dir(dataset)
    width, height = DATASETS[dataset]
    names = split_names(data, split)
    labels = {n: json.loads((data / split / f"{n}.json").read_text()) for n in names}
    total = sum(lab["frames"] for lab in labels.values())
    colour = dataset in COLOUR
    frames = np.lib.format.open_memmap(out / "frames.npy", "w+", np.uint8,
                                       (total, height, width, 3) if colour else (total, height, width))
    shifts = np.zeros((total, 3), np.float32)
    items, boxes, videos = [], [], []
    window = cv2.createHanningWindow((width, height), cv2.CV_32F)
    k = 0
    for name in names:
        lab = labels[name]
        sx, sy = width / lab["width"], height / lab["height"]
        video = decode_frames(data / split / f"{name}.mp4", width, height, colour)
        n = min(lab["frames"], len(video))  # ignore the unlabelled tail
        videos.append([name, lab["class"], k, n])
        for t in range(n):
            frames[k] = video[t]
            if t and not colour:  # no history, so no alignment, for a colour dataset
                shifts[k] = translation(video[t - 1], video[t], window)
            items.append([name, t])
            boxes.append([[CLASS_INDEX[o["cls"]], o["box"][0] * sx, o["box"][1] * sy, o["box"][2] * sx,
                           o["box"][3] * sy] for o in lab["objects"][t]])
            k += 1
    frames.flush()
    del frames
    np.save(out / "shifts.npy", shifts[:k])
    (out / "meta.json").write_text(json.dumps({"items": items, "boxes": boxes, "videos": videos, "n": k}))
    return out


class FrameSet:
    """Cached frames of one split: `frames[i]` uint8 [H, W], `boxes[i]` float32 [n, 5] (cls,x,y,w,h),
    `start[i]` the index of the first frame of i's video, `shifts[i]` (dx, dy, response) from i-1."""

    def __init__(self, split: str, dataset: str = DEFAULT_DATASET):
        d = build_cache(split, dataset)
        meta = json.loads((d / "meta.json").read_text())
        n = meta.get("n", len(meta["items"]))
        self.frames = np.load(d / "frames.npy", mmap_mode="r")[:n]
        self.colour = self.frames.ndim == 4  # RGB frames, used without history
        self.shifts = np.load(d / "shifts.npy")
        self.items = meta["items"]
        self.boxes = [np.array(b, np.float32).reshape(-1, 5) for b in meta["boxes"]]
        self.videos = meta["videos"]
        self.start = np.zeros(n, np.int64)
        self.video_class = [""] * n
        for _, cls, s, m in self.videos:
            self.start[s : s + m] = s
            self.video_class[s : s + m] = [cls] * m

    def __len__(self) -> int:
        return len(self.items)

    def stack(self, i: int, gap: int = 1, aligned: bool = False, still: bool = False) -> np.ndarray:
        """uint8 [H, W, 1 + HISTORY]: frame i then the frames gap, 2*gap, ... before it (copies of
        the oldest available frame at a video's start; copies of frame i when `still`). With
        `aligned`, each earlier frame is shifted by the accumulated phase-correlation translation so
        that static background lines up with frame i."""
        import cv2

        cur = np.asarray(self.frames[i])
        if self.colour:  # uint8 [H, W, 3]: the RGB frame alone
            return cur.copy()
        chans = [cur]
        for k in range(1, HISTORY + 1):
            j = i if still else max(int(self.start[i]), i - k * gap)
            f = np.asarray(self.frames[j])
            if aligned and j < i:
                dx, dy = self.shifts[j + 1 : i + 1, :2].sum(0)
                m = np.float32([[1, 0, dx], [0, 1, dy]])
                f = cv2.warpAffine(f, m, (cur.shape[1], cur.shape[0]), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REPLICATE)
            chans.append(f)
        return np.stack(chans, -1)


# ---------------------------------------------------------------- augmentation

def _resize(img: np.ndarray, w: int, h: int) -> np.ndarray:
    import cv2

    interp = cv2.INTER_AREA if w < img.shape[1] else cv2.INTER_LINEAR
    out = cv2.resize(img, (w, h), interpolation=interp)
    return out.reshape(h, w, *img.shape[2:])


def letterbox(img: np.ndarray, width: int, height: int, pad: int = 114):
    """Centred letterbox of a frame [H, W] or stack [H, W, C] to (height, width); returns img,
    scale, (dx, dy)."""
    h0, w0 = img.shape[:2]
    r = min(width / w0, height / h0)
    nw, nh = round(w0 * r), round(h0 * r)
    im = img if (nw, nh) == (w0, h0) else _resize(img, nw, nh)
    dx, dy = (width - nw) / 2, (height - nh) / 2
    out = np.full((height, width, *img.shape[2:]), pad, np.uint8)
    x0, y0 = int(round(dx - 0.1)), int(round(dy - 0.1))
    out[y0 : y0 + nh, x0 : x0 + nw] = im
    return out, r, (x0, y0)


def _burn_text(f: np.ndarray, rng: np.random.Generator):
    """Camera overlay text (time stamps, sensor names) burned into every frame of the stack alike."""
    import cv2

    h, w = f.shape[:2]
    chars = "0123456789:./-ABCDEFGHIJKLMNOPQRSTUVWXYZ "
    for _ in range(rng.integers(1, 4)):
        s = "".join(rng.choice(list(chars), rng.integers(4, 16)))
        org = (int(rng.integers(0, max(1, w - 40))), int(rng.integers(8, h)))
        scale = float(rng.uniform(0.25, 0.6))
        val = float(rng.choice([0.0, 255.0, rng.uniform(150, 255)]))
        overlay = np.zeros((h, w), np.uint8)
        cv2.putText(overlay, s, org, cv2.FONT_HERSHEY_SIMPLEX, scale, 255, 1, cv2.LINE_AA)
        a = (overlay.astype(np.float32) / 255.0)[..., None]
        f[:] = f * (1 - a) + val * a


def augment(img: np.ndarray, boxes: np.ndarray, out_w: int, out_h: int, rng: np.random.Generator,
            scale=(0.6, 1.7), sensor=True, focus=None):
    """Random scale + crop (biased to contain an object, or the `focus` box [x, y, w, h] when
    given: a hard negative), flips, brightness/contrast, gamma, blur, noise and, with `sensor`,
    the look of other cameras (low resolution upsampled, vignetting, burned-in text). img uint8
    [H, W, C] (a temporal stack: one geometry and gain for all channels, independent noise);
    boxes [n, 5] (cls, x, y, w, h). Returns uint8 [out_h, out_w, C], boxes."""
    import cv2

    h0, w0, nch = img.shape
    s = float(np.exp(rng.uniform(np.log(scale[0]), np.log(scale[1]))))
    nw, nh = max(8, int(round(w0 * s))), max(8, int(round(h0 * s)))
    im = _resize(img, nw, nh)
    b = boxes.copy()
    if focus is not None:  # carried through the geometry as a row of class -1, dropped after the crop
        b = np.vstack([b, np.array([[-1, *focus]], np.float32)])
    b[:, 1:] *= np.array([nw / w0, nh / h0, nw / w0, nh / h0], np.float32)
    # pad to at least the output size (pad value 114, as the letterbox does)
    if nw < out_w or nh < out_h:
        pw, ph = max(out_w, nw), max(out_h, nh)
        canvas = np.full((ph, pw, nch), 114, np.uint8)
        ox, oy = rng.integers(0, pw - nw + 1), rng.integers(0, ph - nh + 1)
        canvas[oy : oy + nh, ox : ox + nw] = im
        im = canvas
        b[:, 1] += ox
        b[:, 2] += oy
        nh, nw = ph, pw
    # crop: keep the focus box, else with p=0.85 a random object, fully inside
    if focus is not None or (len(b) and rng.random() < 0.85):
        k = len(b) - 1 if focus is not None else rng.integers(len(b))
        x, y, w, h = b[k, 1:]
        lo_x, hi_x = max(0, int(np.ceil(x + w - out_w))), min(nw - out_w, int(np.floor(x)))
        lo_y, hi_y = max(0, int(np.ceil(y + h - out_h))), min(nh - out_h, int(np.floor(y)))
        cx = rng.integers(lo_x, hi_x + 1) if hi_x >= lo_x else rng.integers(0, nw - out_w + 1)
        cy = rng.integers(lo_y, hi_y + 1) if hi_y >= lo_y else rng.integers(0, nh - out_h + 1)
    else:
        cx, cy = rng.integers(0, nw - out_w + 1), rng.integers(0, nh - out_h + 1)
    im = im[cy : cy + out_h, cx : cx + out_w]
    b[:, 1] -= cx
    b[:, 2] -= cy
    # clip boxes to the crop, drop those mostly outside
    x1 = np.clip(b[:, 1], 0, out_w)
    y1 = np.clip(b[:, 2], 0, out_h)
    x2 = np.clip(b[:, 1] + b[:, 3], 0, out_w)
    y2 = np.clip(b[:, 2] + b[:, 4], 0, out_h)
    keep = ((x2 - x1) * (y2 - y1) >= 0.4 * b[:, 3] * b[:, 4]) & (x2 - x1 >= 2) & (y2 - y1 >= 2)
    keep &= b[:, 0] >= 0
    b = np.stack([b[:, 0], x1, y1, x2 - x1, y2 - y1], 1)[keep]
    # flips
    if rng.random() < 0.5:
        im = im[:, ::-1]
        b[:, 1] = out_w - b[:, 1] - b[:, 3]
    if rng.random() < 0.15:
        im = im[::-1, :]
        b[:, 2] = out_h - b[:, 2] - b[:, 4]
    f = im.astype(np.float32)
    # another sensor: fewer pixels upsampled (softer edges), vignetting, overlay text
    if sensor and rng.random() < 0.15:
        r = rng.uniform(0.5, 0.8)
        small = cv2.resize(f, (max(8, int(out_w * r)), max(8, int(out_h * r))), interpolation=cv2.INTER_AREA)
        f = cv2.resize(small, (out_w, out_h), interpolation=cv2.INTER_LINEAR).reshape(out_h, out_w, nch)
    # photometric: contrast/brightness around the mean, gamma, blur (one gain for the stack)
    if rng.random() < 0.8:
        m = f.mean()
        f = (f - m) * rng.uniform(0.5, 1.5) + m + rng.uniform(-40, 40)
    if rng.random() < 0.3:
        f = 255.0 * (np.clip(f, 0, 255) / 255.0) ** rng.uniform(0.7, 1.4)
    if rng.random() < 0.15:
        f = cv2.GaussianBlur(f, (0, 0), rng.uniform(0.4, 1.0)).reshape(out_h, out_w, nch)
    if sensor and rng.random() < 0.2:
        yy, xx = np.mgrid[0:out_h, 0:out_w].astype(np.float32)
        rr = ((xx - rng.uniform(0.3, 0.7) * out_w) ** 2 + (yy - rng.uniform(0.3, 0.7) * out_h) ** 2) / (
            0.25 * (out_w**2 + out_h**2))
        f = f * (1 - rng.uniform(0.1, 0.5) * rr)[..., None]
    if sensor and rng.random() < 0.2:
        _burn_text(f, rng)
    if rng.random() < 0.5:  # sensor noise differs from frame to frame
        f = f + rng.normal(0, rng.uniform(1, 8), f.shape).astype(np.float32)
    return np.clip(f, 0, 255).astype(np.uint8), b.astype(np.float32)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="decode the videos into training/.cache")
    ap.add_argument("--data", default=DEFAULT_DATASET, choices=sorted(DATASETS))
    a = ap.parse_args()
    for split in ("train", "val"):
        d = build_cache(split, a.data)
        fs = FrameSet(split, a.data)
        print(split, d, len(fs), "frames", sum(len(b) for b in fs.boxes), "boxes", flush=True)
