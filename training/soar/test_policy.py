"""The SOAR reward, reference actions and trajectories (numpy only; run in CI)."""

import numpy as np
import pytest

from policy import (ALPHA, BETA, GAMMA_K, normalise, reference_actions, reward, score, state,
                    trajectory, transitions)


def window(acc, conf=0.5):
    obs = {"laplacian_var": 1.0, "activation": 2.0, "conf_mean": conf, "conf_min": conf, "objects": 1.0,
           "motion_px": 0.5, "lost_frac": 0.0}
    return {"acc": acc, "obs": [obs] * len(acc)}


def test_the_reference_is_the_cheapest_size_within_one_point_of_the_best():
    ws = [window([0.50, 0.80, 0.805]), window([0.70, 0.70, 0.70]), window([0.2, 0.4, 0.9])]
    assert reference_actions(ws).tolist() == [1, 0, 2]


def test_the_reward_is_the_papers_sum_of_terms():
    ref = np.array([2, 1, 0, 0, 2])
    cost = np.array([0.25, 0.6, 1.0])
    # decision j = 1 picks a = 1 after a_prev = 2: delta_j = 0, delta_{j-1} = 0
    got = reward(1, 1, 2, ref, cost, 0.3)
    align = ALPHA[0] * 1 + ALPHA[1] * 1 + ALPHA[2] * (GAMMA_K[0] * 1 + GAMMA_K[1] * 0.5 + GAMMA_K[2] * 0.5)
    assert got == pytest.approx(align + 0.0 + 0.0 - (0.3 * 0.6 + BETA))
    # two levels off the reference: S = 0 and R_corr = -1; no switch, no switch penalty
    got = reward(2, 2, 2, ref, cost, 0.6)
    align = ALPHA[0] * 0 + ALPHA[1] * score(1) + ALPHA[2] * (GAMMA_K[0] * 0 + GAMMA_K[1] * 0 + GAMMA_K[2] * 1)
    assert got == pytest.approx(align + (0 - score(1)) - 1.0 - 0.6 * 1.0)
    assert score(np.array([0, 1, 2, 3])).tolist() == [1.0, 0.5, 0.0, 0.0]


def test_trajectories_follow_their_strategy():
    rng = np.random.default_rng(0)
    ref = np.array([2, 1, 1, 0, 2, 1, 1, 0, 2, 2] * 5)
    aggressive = trajectory("aggressive", ref, 3, rng)
    conservative = trajectory("conservative", ref, 3, rng)
    unstable = trajectory("unstable", ref, 3, rng)
    assert aggressive[0] == conservative[0] == 2
    assert (aggressive[1:] <= ref[1:]).all() and (conservative[1:] >= ref[1:]).all()
    assert (np.diff(unstable) != 0).all()


def test_states_hold_the_last_window_at_the_size_seen_and_transitions_end_each_video():
    ws = [window([0.5, 0.6, 0.7], conf=c) for c in (0.1, 0.2, 0.3, 0.4)]
    s = state(ws, 2, 1, 2, 3)
    assert s.tolist() == pytest.approx([0.5, 1.0, 2.0, 0.2, 0.2, 1.0, 0.5, 0.0, 1.0])
    header = {"sizes": ["160x128", "256x192", "320x256"]}
    obs, acts, rews, terms = transitions({"v": ws}, header, 0.3, per_video=2, seed=0)
    assert obs.shape == (6, 9) and terms.tolist() == [0, 0, 1, 0, 0, 1]
    x = normalise(obs, obs.min(0), obs.max(0))
    assert x.min() >= 0.0 and x.max() <= 1.0
