"""SOAR's offline RL data and reward (Tang, Zhao et al., Sec. III-D/E), from `uavtrack soar
collect` records: reference actions, diversified trajectories, the paper's reward, the state.

Indexing. Decision j picks a_j, the size of window j, from the state s_j of window j-1 (seen at
size a_{j-1}; the state also holds a_{j-1} as the current size and a_{j-2} as the previous
action). delta_j = a_j - a*_j. With the paper's t = the window just seen and t+1 = the window the
action is for, its terms read:
  R_align = a1 S(delta_j) + a2 S(delta_{j-1}) + a3 sum_{k=1..3} g_k S(a_j - a*_{j+k-1})
  R_grad  = S(delta_j) - S(delta_{j-1})
  R_corr  = -[|delta_j| >= 2]
  C_eff   = w_comp cost(a_j) + beta [a_j != a_{j-1}],  cost = area / largest area
  S(d)    = max(0, 1 - lambda |d|)
Lookahead references past a video's last window use its last window's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

LAMBDA = 0.5
ALPHA = (0.75, -0.10, 0.40)
GAMMA_K = (0.5, 0.3, 0.2)
BETA = 0.1
DISCOUNT = 0.9
MODES = {"conservative": 0.3, "aggressive": 0.6}
TOLERANCE = 0.01  # 1.0 point of window ACC (scores are 0..1)
OBS_KEYS = ["laplacian_var", "activation", "conf_mean", "conf_min", "objects", "motion_px", "lost_frac"]
STRATEGIES = ["aggressive", "conservative", "planned", "unstable"]


def load(path: Path):
    """(header, {video: [window records in order]})."""
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    videos: dict[str, list] = {}
    for line in lines[1:]:
        r = json.loads(line)
        videos.setdefault(r["video"], []).append(r)
    for v in videos.values():
        v.sort(key=lambda r: r["window"])
    return header, videos


def select_sizes(header, videos, sizes: list[str] | None):
    """The records restricted to `sizes` (a subset of the collected ones, in order): a policy over
    fewer sizes learns from the same runs."""
    if not sizes:
        return header, videos
    idx = [header["sizes"].index(s) for s in sizes]
    keys = ["acc", "gflops", "detector_ms", "obs"]
    picked = {v: [{**r, **{k: [r[k][i] for i in idx] for k in keys}} for r in ws] for v, ws in videos.items()}
    return {**header, "sizes": list(sizes)}, picked


def sizes_cost(header) -> np.ndarray:
    areas = np.array([np.prod([int(x) for x in s.split("x")]) for s in header["sizes"]], float)
    return areas / areas[-1]


def reference_actions(windows) -> np.ndarray:
    """Per window the cheapest size whose ACC is within 1.0 point of the best size's."""
    out = []
    for r in windows:
        acc = np.array(r["acc"])
        out.append(int(np.flatnonzero(acc >= acc.max() - TOLERANCE)[0]))
    return np.array(out)


def observation(r, size: int) -> list[float]:
    o = r["obs"][size]
    return [o[k] for k in OBS_KEYS]


def state(windows, j: int, a_prev: int, a_prev2: int, n_sizes: int) -> np.ndarray:
    """s_j: window j-1 seen at a_prev, with a_prev2 the action before it (raw, as the runtime)."""
    scale = 1.0 / max(n_sizes - 1, 1)
    return np.array([a_prev * scale, *observation(windows[j - 1], a_prev), a_prev2 * scale], np.float32)


def score(d):
    return np.maximum(0.0, 1.0 - LAMBDA * np.abs(d))


def reward(a, j: int, a_prev: int, ref: np.ndarray, cost: np.ndarray, w_comp: float) -> float:
    last = len(ref) - 1
    d_j, d_prev = a - ref[j], a_prev - ref[j - 1]
    align = ALPHA[0] * score(d_j) + ALPHA[1] * score(d_prev) + ALPHA[2] * sum(
        g * score(a - ref[min(j + k, last)]) for k, g in enumerate(GAMMA_K))
    grad = score(d_j) - score(d_prev)
    corr = -1.0 if abs(d_j) >= 2 else 0.0
    eff = w_comp * cost[a] + BETA * (a != a_prev)
    return float(align + grad + corr - eff)


def trajectory(strategy: str, ref: np.ndarray, n_sizes: int, rng: np.random.Generator) -> np.ndarray:
    """Actions a_0..a_{n-1} of one diversified trajectory (the paper's four strategies; a_0 is
    the largest size, where a stream starts)."""
    n, top = len(ref), n_sizes - 1
    a = np.empty(n, int)
    a[0] = top
    period = int(rng.integers(2, 6))
    for j in range(1, n):
        if strategy == "aggressive":  # probe the savings: at or below the reference, often the smallest
            a[j] = 0 if rng.random() < 0.4 else int(rng.integers(0, ref[j] + 1))
        elif strategy == "conservative":  # verify at or above the reference: shows wasted compute
            a[j] = top if rng.random() < 0.4 else int(rng.integers(ref[j], top + 1))
        elif strategy == "planned":  # scheduled changes: hold each size for `period` windows
            a[j] = a[j - 1] if j % period else int(rng.integers(0, n_sizes))
        else:  # unstable switching: a different size every window
            a[j] = int(rng.choice([s for s in range(n_sizes) if s != a[j - 1]]))
    return a


def transitions(videos, header, w_comp: float, per_video: int, seed: int):
    """Observations (raw), actions, rewards, terminals over `per_video` trajectories a video,
    strategies drawn uniformly."""
    rng = np.random.default_rng(seed)
    n_sizes = len(header["sizes"])
    cost = sizes_cost(header)
    obs, acts, rews, terms = [], [], [], []
    for name in sorted(videos):
        windows = videos[name]
        if len(windows) < 3:
            continue
        ref = reference_actions(windows)
        for _ in range(per_video):
            a = trajectory(STRATEGIES[int(rng.integers(len(STRATEGIES)))], ref, n_sizes, rng)
            for j in range(1, len(windows)):
                a_prev2 = a[j - 2] if j >= 2 else a[0]
                obs.append(state(windows, j, a[j - 1], a_prev2, n_sizes))
                acts.append(a[j])
                rews.append(reward(a[j], j, a[j - 1], ref, cost, w_comp))
                terms.append(1.0 if j == len(windows) - 1 else 0.0)
    return np.array(obs, np.float32), np.array(acts), np.array(rews, np.float32), np.array(terms, np.float32)


def normalise(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    span = np.where(hi > lo, hi - lo, 1.0)
    return np.where(hi > lo, np.clip((x - lo) / span, 0.0, 1.0), 0.0).astype(np.float32)
