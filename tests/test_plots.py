"""The plots' level of detail: what is drawn keeps every extreme of what was simulated."""

import numpy as np

from diffbot_mj.report._plots import BUCKETS, lod


def test_lod_keeps_the_extremes_of_every_bucket_and_the_ends():
    rng = np.random.default_rng(0)
    n = 80_001
    t = np.arange(n) * 1e-3
    y = np.cumsum(rng.normal(size=n)) + 50 * (rng.random(n) < 1e-4)    # a walk with rare spikes
    t2, y2 = lod(t, y)
    assert len(t2) <= 2 * BUCKETS + 1 + n % BUCKETS + 1 and np.all(np.diff(t2) > 0)
    assert t2[0] == t[0] and t2[-1] == t[-1]
    assert y2.max() == y.max() and y2.min() == y.min()
    k = n // BUCKETS
    for b in rng.integers(0, BUCKETS, 50):                           # every bucket's min and max are drawn
        seg = y[b * k:(b + 1) * k]
        inside = y2[(t2 >= t[b * k]) & (t2 <= t[(b + 1) * k - 1])]
        assert seg.max() in inside and seg.min() in inside


def test_lod_leaves_short_or_gappy_series_alone():
    t = np.arange(100.0)
    assert lod(t, t)[0] is t
    y = np.arange(10_000.0)
    y[5] = np.nan
    assert len(lod(np.arange(10_000.0), y)[1]) == 10_000
