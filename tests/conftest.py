import numpy as np
import pytest

import seepdem


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_polydisperse(rng, n, lo, hi, rmin, rmax, max_tries=200000):
    """Non-overlapping random spheres (radius uniform in log between rmin and rmax) in a box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pos, rad = [], []
    tries = 0
    while len(pos) < n and tries < max_tries:
        tries += 1
        r = float(np.exp(rng.uniform(np.log(rmin), np.log(rmax))))
        x = rng.uniform(lo + r, hi - r)
        if pos:
            d = np.linalg.norm(np.asarray(pos) - x, axis=1)
            if np.any(d < np.asarray(rad) + r):
                continue
        pos.append(x)
        rad.append(r)
    return np.asarray(pos), np.asarray(rad)


def brute_pairs(pos, rad, cut_extra):
    """Set of (id_a, id_b) with a < b whose gap is below cut_extra (O(N^2))."""
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    cut = rad[:, None] + rad[None, :] + cut_extra
    i, j = np.nonzero(np.triu(d < cut, k=1))
    return set(zip(i.tolist(), j.tolist()))


@pytest.fixture
def make_model():
    def _make(threads=2, **kw):
        return seepdem.Model(threads=threads, **kw)
    return _make
