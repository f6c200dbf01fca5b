"""The OpenMP environment cannot shrink a team under the engine: every parallel region splits its
work into one block per thread, so a thread that OpenMP does not start would leave its block
undone (forces missing on half the bed, rows missing from the neighbour list).  OMP_DYNAMIC=true
(the runtime sizes a team by the machine's load) and OMP_THREAD_LIMIT did that silently; the
core now asks for a team it is sure to get (cpp/seepdem/threads.hpp).  Each run is a process of
its own, since OpenMP reads its environment once."""
import json
import os
import subprocess
import sys

import numpy as np

SCRIPT = r"""
import json, sys
import numpy as np
import seepdem
from seepdem import ContactModel, Linear, LinearSpring, Viscous
threads = int(sys.argv[1])
rng = np.random.default_rng(5)
k = 12
g = np.stack(np.meshgrid(*[np.arange(k)] * 3, indexing="ij"), -1).reshape(-1, 3)
pos = 0.002 + 0.00198 * g + rng.normal(0.0, 2e-5, (k ** 3, 3))
rad = rng.uniform(0.00098, 0.00102, k ** 3)
m = seepdem.Model(threads=threads)
m.add_balls(pos, rad, density=2600.0, velocity=rng.normal(0.0, 0.01, (k ** 3, 3)))
m.add_box_walls(np.zeros(3), np.full(3, 0.002 + 0.00198 * (k - 1) + 0.002))
m.set_contact(ContactModel(normal=Linear(kn=2e4, ks=1e4), damping=Viscous(0.2, 0.0), tangential=LinearSpring(0.5)))
m.gravity = [0, 0, -9.81]
m.dt = 2e-6
m.cycle(30)
m._engine.invalidate()   # a neighbour build in the run as well
m.cycle(10)
o = np.argsort(m.balls.id)
from seepdem.fluid.grid import make_grid
from seepdem.fluid.porosity import compute_porosity
phi = compute_porosity(make_grid([0, 0, 0], [0.03, 0.03, 0.03], shape=(5, 5, 5)), pos, rad, method="exact",
                       threads=threads, backend="cpp")
print(json.dumps({"threads": m.threads, "force": m.balls.force[o].tolist(), "pos": m.balls.position[o].tolist(),
                  "porosity": np.asarray(phi.porosity).ravel().tolist()}))
"""


def run(threads, **env):
    e = dict(os.environ)
    for key in ("OMP_DYNAMIC", "OMP_THREAD_LIMIT", "OMP_NUM_THREADS"):
        e.pop(key, None)
    e.update(env)
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(threads)], env=e, capture_output=True, text=True,
                         check=True)
    d = json.loads(out.stdout.strip().splitlines()[-1])
    return np.array(d["force"]), np.array(d["pos"]), np.array(d["porosity"])


def test_dynamic_adjustment_does_not_shrink_the_team():
    f2, x2, p2 = run(2)
    # (OMP_NUM_THREADS=1 caps libgomp's dynamic team at 1 on any machine; the model asks for 2)
    fd, xd, pd = run(2, OMP_DYNAMIC="true", OMP_NUM_THREADS="1")
    # the same team, so the same bits
    assert np.array_equal(f2, fd)
    assert np.array_equal(x2, xd)
    assert np.array_equal(p2, pd)


def test_a_thread_limit_runs_the_blocks_on_the_threads_there_are():
    f1, x1, p1 = run(1)
    fl, xl, pl = run(2, OMP_THREAD_LIMIT="1")
    # one thread does the work of both blocks: the 1-thread numbers to round-off (the balls'
    # order follows the asked-for count, so the sums' order differs); a block left undone
    # would miss whole forces (relative error of order 1)
    scale = np.abs(f1).max()
    assert scale > 0
    assert np.abs(fl - f1).max() <= 1e-9 * scale
    assert np.abs(xl - x1).max() <= 1e-12
    # the porosity deposit: one partial grid either way, the same bits
    assert np.array_equal(pl, p1)
