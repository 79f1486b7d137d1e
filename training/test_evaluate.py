"""Worked examples for the evaluation code (numpy only; CI runs them with pytest):

    python3 -m pytest training/test_evaluate.py
"""

import numpy as np

from evaluate import ap101, confusion, match, nms


def test_perfect():
    tp = np.ones(4)
    assert ap101(tp, np.array([0.9, 0.8, 0.7, 0.6]), 4) == 1.0


def test_half():
    # 2 gt; detections by score: TP, FP, TP -> precision envelope 1.0 up to recall 0.5,
    # then 2/3 up to recall 1.0: AP = (51 * 1.0 + 50 * 2/3) / 101
    ap = ap101(np.array([1.0, 0.0, 1.0]), np.array([0.9, 0.8, 0.7]), 2)
    assert abs(ap - (51 + 50 * 2 / 3) / 101) < 1e-9, ap


def test_missed():
    # 1 of 2 gt found, no FP: precision 1 up to recall 0.5 -> 51/101
    assert abs(ap101(np.array([1.0]), np.array([0.5]), 2) - 51 / 101) < 1e-9


def test_match_and_nms():
    gt = np.array([[0, 0, 10, 10]], float)
    det = np.array([[0, 0, 10, 10], [1, 1, 11, 11]], float)
    tp = match(det, np.array([0.9, 0.8]), gt)
    assert tp[:, 0].tolist() == [1, 0]  # the duplicate is a false positive
    assert nms(det, np.array([0.9, 0.8]), 0.5).tolist() == [0]


def _table():
    return {"drone_box_on": {"drone": 0, "bird": 0, "airplane": 0, "helicopter": 0, "background": 0},
            "drone_label": {"found_as_drone": 0, "found_as_other": 0, "missed": 0}}


def test_confusion_sorts_drone_boxes_by_what_they_cover():
    # Labels: a drone at (0,0) and a bird at (50,50); classes 0 = drone, 1 = bird.
    gb = np.array([[0, 0, 10, 10], [50, 50, 60, 60]], float)
    gc = np.array([0, 1])
    # A drone box on the drone, a drone box on the bird (IoU ~0.68), one on empty sky, and a
    # weak drone box below the threshold that is not counted.
    b = np.array([[0, 0, 10, 10], [51, 51, 61, 61], [100, 100, 110, 110], [0, 0, 10, 10]], float)
    s = np.array([0.9, 0.8, 0.7, 0.1])
    c = np.array([0, 0, 0, 0])
    t = _table()
    confusion(b, s, c, gb, gc, 0.25, t)
    assert t["drone_box_on"] == {"drone": 1, "bird": 1, "airplane": 0, "helicopter": 0, "background": 1}
    assert t["drone_label"] == {"found_as_drone": 1, "found_as_other": 0, "missed": 0}
    # The drone found only as a bird box, then not at all.
    t = _table()
    confusion(b[:1], s[:1], np.array([1]), gb, gc, 0.25, t)
    assert t["drone_label"]["found_as_other"] == 1
    t = _table()
    confusion(np.zeros((0, 4)), np.zeros(0), np.zeros(0, int), gb, gc, 0.25, t)
    assert t["drone_label"]["missed"] == 1
