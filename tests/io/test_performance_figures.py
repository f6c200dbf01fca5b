"""The cost figures a run's sidecar keeps (``performance``): contacts, pairs and engine bytes
per ball, the process's peak resident set and the builds, on a lattice whose contacts are known."""
import json
import sys

import numpy as np
import pytest

import seepdem
from seepdem.io.runner import peak_rss_bytes, performance_figures


def lattice(n: int, r: float, spacing: float) -> np.ndarray:
    g = np.arange(n) * spacing
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)


@pytest.mark.parametrize("n", [2, 4])
def test_contacts_per_ball_on_a_simple_cubic_lattice(n):
    # n^3 balls of radius r, 1.9 r apart: each touches its face neighbours only (the diagonal
    # ones are 2.69 r away), so there are 3 n^2 (n - 1) contacts, two ball-ends each
    r = 1e-3
    m = seepdem.Model(threads=1)
    m.add_balls(lattice(n, r, 1.9 * r), np.full(n**3, r), density=2600.0)
    m.set_contact(seepdem.LinearContact(kn=1e5, friction=0.3))
    f = performance_figures(m)
    assert f["balls"] == n**3
    assert f["contacts_per_ball"] == pytest.approx(2.0 * 3 * n * n * (n - 1) / n**3, rel=1e-15)
    assert f["pairs_per_ball"] == m.stats()["pairs"] / n**3
    assert f["pairs_per_ball"] >= f["contacts_per_ball"] / 2       # every contact is a neighbour pair
    assert f["engine_bytes_per_ball"] == m.memory_bytes() / n**3
    assert f["builds"] == m._engine.builds >= 1
    if sys.platform.startswith("linux"):
        rss = peak_rss_bytes()
        status = dict(line.split(":", 1) for line in open("/proc/self/status"))
        hwm = int(status["VmHWM"].split()[0]) * 1024                 # the same figure from /proc
        assert f["peak_rss_bytes"] <= rss and abs(rss - hwm) <= 4 << 20
        assert f["peak_rss_bytes_per_ball"] == f["peak_rss_bytes"] / n**3
    json.dumps(f)                                                     # (the sidecar is JSON)


def test_a_model_whose_balls_are_all_gone_gives_no_per_ball_figures():
    m = seepdem.Model(threads=1)
    m.add_balls(np.zeros((1, 3)), [1e-3], density=2600.0)
    m.set_contact(seepdem.LinearContact(kn=1e5))
    m.delete_balls([int(m.balls.id[0])])
    f = performance_figures(m)
    assert f["balls"] == 0
    assert f["contacts_per_ball"] is None and f["engine_bytes_per_ball"] is None
