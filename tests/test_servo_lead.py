"""The servo-lead count (experiments/servo_lead.py): pure numpy, no physics."""

import numpy as np
import pytest

from experiments import servo_lead as sl


def test_lead_by_clip_counts_frames_over_the_residual():
    qv = np.array([[1.0, 0.0], [6.0, 0.0], [0.0, -7.0], [0.0, 0.0]])  # rad/s, two hinges
    rows = sl.lead_by_clip(qv, np.array([0.1, 0.1]), [0, 2], [2, 2], limit=0.5)
    # clip 0: largest leads 0.1, 0.6 rad; clip 1: 0.7 (a negative speed counts), 0
    assert [r["share_over_limit"] for r in rows] == [0.5, 0.5]
    assert [r["median_max_lead_rad"] for r in rows] == pytest.approx([0.35, 0.35])
    assert [r["frames"] for r in rows] == [2, 2]
    # a servo with no damping needs no lead
    assert sl.lead_by_clip(qv, np.zeros(2), [0], [4], limit=0.5)[0]["share_over_limit"] == 0.0


def test_spearman_ranks_with_ties():
    assert sl.spearman([1, 2, 3], [30, 20, 10]) == pytest.approx(-1.0)
    assert sl.spearman([1, 1, 2], [1, 2, 3]) == pytest.approx(1.5 / np.sqrt(3))  # tied ranks share 0.5
    assert np.isnan(sl.spearman([1, 1, 1], [1, 2, 3]))
