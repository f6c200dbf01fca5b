"""The run loop's divergence check (io/runner.py check_divergence, one pass of the engine over
the balls: Engine.sanity_scan) against a numpy reference of the same rules, ball by ball."""
import numpy as np
import pytest

import seepdem
from seepdem.io import runner as R


def reference(x, v, r, dt, box):
    """The rules in numpy: the first non-finite ball, the first of the fastest (|v| dt / r)
    finite balls and its fraction, the first ball further outside the box than its size."""
    bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1))
    nonfinite = int(np.argmax(bad)) if bad.any() else -1
    ok = np.flatnonzero(~bad)
    frac = np.sqrt((v[ok] ** 2).sum(axis=1)) * dt / r[ok]
    k = int(np.argmax(frac)) if len(ok) else -1
    fastest, fraction = (int(ok[k]), float(frac[k])) if k >= 0 else (-1, 0.0)
    outside = -1
    if box is not None:
        lo, hi = np.asarray(box[0], float), np.asarray(box[1], float)
        size = hi - lo
        out = ~bad & np.any((x < lo - size) | (x > hi + size), axis=1)
        outside = int(np.argmax(out)) if out.any() else -1
    return nonfinite, fastest, fraction, outside


def model(n, threads, seed):
    rng = np.random.default_rng(seed)
    m = seepdem.Model(threads=threads)
    m.add_balls(rng.uniform(0.0, 1.0, (n, 3)), rng.uniform(0.002, 0.02, n), density=2600.0)
    m.dt = 1e-5
    m.balls.velocity = rng.normal(0.0, 1.0, (n, 3))
    return m, rng


@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("n", [1, 7, 20_000])
def test_the_scan_finds_the_balls_numpy_finds(threads, n):
    box = ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    for seed in range(6):
        m, rng = model(n, threads, seed)
        x, v = m.balls.position, m.balls.velocity   # views: edited in place below
        if seed >= 1:   # balls far outside the box (beyond its size) along one axis, either side
            for _ in range(rng.integers(1, 4)):
                i, c = rng.integers(n), rng.integers(3)
                x[i, c] = rng.choice([-1.5, 2.5])
        if seed >= 2:   # a tie for the fastest: two balls of equal radius and equal speed
            i, j = sorted(rng.choice(n, 2, replace=False)) if n > 1 else (0, 0)
            s = 10.0 * np.abs(v).max()
            v[i] = v[j] = (s, 0.0, 0.0)
            if i != j and m.balls.radius[i] != m.balls.radius[j]:
                v[j] *= m.balls.radius[j] / m.balls.radius[i]
        if seed >= 3:   # non-finite positions and velocities
            for bad in (np.nan, np.inf, -np.inf):
                i, c = rng.integers(n), rng.integers(3)
                (x if rng.integers(2) else v)[i, c] = bad
        m.invalidate()
        for b in (box, None):
            got = m._engine.sanity_scan(m.dt, *(b if b is not None else (None, None)))
            want = reference(np.asarray(x), np.asarray(v), m.balls.radius, m.dt, b)
            assert got[0] == want[0] and got[1] == want[1] and got[3] == want[3], (seed, b, got, want)
            assert got[2] == pytest.approx(want[2], rel=1e-14, abs=0.0)


def test_the_messages_name_the_first_offending_ball():
    m, _ = model(50, 2, 0)
    m.balls.velocity = np.zeros((50, 3))
    assert R.check_divergence(m, ((0, 0, 0), (1, 1, 1))) is None
    x = m.balls.position
    x[17] = (3.5, 0.5, 0.5)            # more than the box's size past its side
    x[30] = (0.5, -2.5, 0.5)
    m.invalidate()
    msg = R.check_divergence(m, ((0, 0, 0), (1, 1, 1)))
    assert msg.startswith(f"ball id {int(m.balls.id[17])} left the domain (at [3.5, 0.5, 0.5] m, container "
                          "[0.0, 0.0, 0.0] .. [1.0, 1.0, 1.0] m)")
    assert R.check_divergence(m) is None          # no box: nothing left
    v = np.zeros((50, 3))
    r = m.balls.radius
    v[40] = (0.2 * r[40] / m.dt, 0.0, 0.0)        # 0.2 of its radius a step (the limit is 0.1)
    v[45] = (0.05 * r[45] / m.dt, 0.0, 0.0)
    m.balls.velocity = v
    msg = R.check_divergence(m)
    assert msg.startswith(f"ball id {int(m.balls.id[40])} moves 0.2 of its radius per step (speed "
                          f"{0.2 * r[40] / m.dt:.3g} m/s)")
    x = m.balls.position
    x[44, 1] = np.nan
    m.invalidate()
    assert R.check_divergence(m).startswith(f"ball id {int(m.balls.id[44])} has a non-finite position")
    with pytest.raises(ValueError, match="both lo and hi"):
        m._engine.sanity_scan(m.dt, (0.0, 0.0, 0.0), None)
