"""The soak's memory slope (``ros.testing.floor_slope_mb_per_min``) on the shape of the output
process's memory: a sawtooth of 2.4 MB a second (the MCAP chunk buffer) over a noisy floor.
ROS-free (numpy only)."""
from __future__ import annotations

import numpy as np
import pytest

from ullt_ros.ros.testing import FLOOR_BLOCK, floor_slope_mb_per_min, slope_mb_per_min


@pytest.mark.parametrize("seed", range(4))
def test_floor_slope_reads_a_leak_and_not_a_raised_last_block(seed):
    """150 s sampled every 50 ms, the last 10 s block raised 1 MB (a buffer held a while at
    the window's end): flat reads flat and a leak of the limit's size, 0.2 MB/min, reads 0.2;
    a least-squares line through the same block floors reads both 0.1 MB/min too high."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 150.0, 3000))
    saw = 2.4 * (t % 1.05) / 1.05 + rng.normal(0.0, 0.05, t.size)
    saw[t >= 140.0] += 1.0
    for leak in (0.0, 0.2):
        mb = 77.0 + saw + leak * t / 60.0
        assert abs(floor_slope_mb_per_min(t, mb) - leak) < 0.05, leak
        idx = np.floor(t / FLOOR_BLOCK).astype(int)
        blocks = np.unique(idx)
        floors = [mb[idx == b].min() for b in blocks]
        assert slope_mb_per_min((blocks + 0.5) * FLOOR_BLOCK, floors) - leak > 0.1


def test_floor_slope_needs_two_blocks():
    with pytest.raises(ValueError):
        floor_slope_mb_per_min([0.0, 1.0, 2.0], [1.0, 1.0, 1.0])
