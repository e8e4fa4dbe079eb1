"""The force monitor's statistics (AxleTracker, SlidingRms) against batch computations, no ROS."""

import math

import numpy as np
import pytest

from vt_dynamics.analysis.axle_tracker import AxleTracker
from vt_dynamics.analysis.running import SlidingRms

NS = 1_000_000_000


def test_sliding_rms_matches_batch_unit_level():
    rng = np.random.default_rng(3)
    forces = rng.normal(0.0, 1500.0, 25_000) * np.linspace(0.1, 3.0, 25_000)
    tracker = AxleTracker(window_s=2.0, spectrum_window_s=4.0, spectrum_segment_s=1.0,
                          max_gap_s=2.0)
    stamps = 7 * NS + np.arange(forces.size, dtype=np.int64) * 1_000_000
    for start in range(0, forces.size, 333):
        tracker.update(stamps[start:start + 333], forces[start:start + 333])
        end = min(start + 333, forces.size)
        batch = math.sqrt(np.mean(np.square(forces[max(0, end - 2000):end])))
        assert tracker.rms_window_n == pytest.approx(batch, rel=1e-9)
    assert tracker.run.value == pytest.approx(math.sqrt(np.mean(forces ** 2)), rel=1e-12)
    assert SlidingRms(2000).window_samples == 2000
