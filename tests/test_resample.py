"""Resampling: block means of readings and majority of labels, against a plain loop."""

import numpy as np

from rcnav.sim.resample import block_heading, block_majority, block_mean


def test_block_mean_and_majority_against_loops():
    rng = np.random.default_rng(1)
    x = rng.random((600, 17)).astype(np.float32)
    labels = rng.integers(-1, 5, 600).astype(np.int16)
    mean = block_mean(np, x, 100)
    majority = block_majority(np, labels, 100, 6, lowest=-1)
    for b in range(6):
        block = labels[b * 100:(b + 1) * 100]
        counts = {v: int((block == v).sum()) for v in range(-1, 5)}
        best = max(counts.values())
        assert majority[b] == min(v for v, c in counts.items() if c == best)
        assert np.allclose(mean[b], x[b * 100:(b + 1) * 100].mean(axis=0), atol=1e-6)


def test_circular_heading_mean():
    heading = np.array([np.pi - 0.1, -np.pi + 0.1] * 50)
    assert abs(abs(block_heading(np, heading, 100)[0]) - np.pi) < 1e-6
