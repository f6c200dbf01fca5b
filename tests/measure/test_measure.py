"""Measurements: lattice porosity (analytic), sphere regions against Monte Carlo, Love-Weber
stress against wall stresses, coordination, displacements, mass, equilibrium, recorder."""
import csv
import math

import numpy as np
import pytest

import seepdem
from seepdem import generate as G
from seepdem import measure as M


def cubic_lattice(n, r, spacing=None):
    a = 2 * r if spacing is None else spacing
    g = (np.arange(n) + 0.5) * a
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    return x, np.full(len(x), r), a


def test_lattice_porosity_box_regions_match_analytic():
    """Simple cubic packing of touching spheres: n = 1 - pi/6 in any box spanning whole unit
    cells, wherever its faces cut the spheres."""
    x, r, a = cubic_lattice(16, 1e-3)
    exact = 1 - math.pi / 6
    cases = [((3.3, 4.1, 5.77), (6, 5, 7)), ((2.0, 2.5, 2.999), (1, 1, 1)), ((4.5, 4.5, 4.5), (8, 8, 8))]
    for off, cells in cases:
        lo = np.array(off) * a
        reg = M.BoxRegion(lo, lo + np.array(cells) * a)
        assert reg.porosity((x, r)) == pytest.approx(exact, rel=1e-3)
    # 12 unit cells per side cut 3 x 4 x 2: each box spans 4 x 3 x 6 whole unit cells
    grid = M.region_grid(np.full(3, 2.3 * a), np.full(3, 14.3 * a), (3, 4, 2), kind="box")
    assert grid.porosity((x, r)).shape == (3, 4, 2)
    assert np.allclose(grid.porosity((x, r)), exact, rtol=1e-3)
    # centre counting would say 0 (or 1) here: a box inside one ball is all solid, and the
    # gap at a lattice corner between 8 balls is mostly void
    assert M.BoxRegion((7.3 * a,) * 3, (7.7 * a,) * 3).porosity((x, r)) == pytest.approx(0.0, abs=1e-12)
    corner = M.BoxRegion((7.6 * a,) * 3, (8.4 * a,) * 3)
    assert corner.contains(x).sum() == 0 and 0.5 < corner.porosity((x, r)) < 1.0


def test_sphere_region_against_monte_carlo(rng):
    spec = G.generate(G.Box((0, 0, 0), (0.02, 0.02, 0.02)), [G.SizeGroup.uniform("a", 1e-3, 2e-3, 1.0)], 0.62,
                      seed=3)
    reg = M.SphereRegion((0.01, 0.011, 0.0095), 0.006)
    n = reg.porosity(spec)
    # Monte Carlo: 2e5 uniform points in the region, solid if inside any ball
    p = rng.normal(size=(200_000, 3))
    p = p / np.linalg.norm(p, axis=1)[:, None] * 0.006 * rng.random(200_000)[:, None] ** (1 / 3) + reg.center
    near = np.linalg.norm(spec.positions - reg.center, axis=1) < 0.006 + spec.radii
    solid = np.zeros(len(p), dtype=bool)
    for c, rr in zip(spec.positions[near], spec.radii[near]):
        solid |= np.sum((p - c) ** 2, axis=1) < rr * rr
    mc = 1 - solid.mean()
    assert abs(n - mc) < 4 * math.sqrt(mc * (1 - mc) / len(p))
    # a grid of spheres: results in the grid's shape, each as the single region
    grid = M.region_grid((0, 0, 0), (0.02, 0.02, 0.02), (3, 3, 10))
    por = grid.porosity(spec)
    assert por.shape == (3, 3, 10) and len(grid) == 90
    assert grid[1, 2, 7].radius == pytest.approx(0.001)              # half the smallest cell side
    assert por[1, 2, 7] == pytest.approx(grid[1, 2, 7].porosity(spec), abs=1e-15)
    assert np.allclose(grid.centers[1, 2, 7], grid[1, 2, 7].center)
    assert M.porosity(spec, reg) == n
    assert M.solid_fraction(spec, reg, group="a") == pytest.approx(1 - n)


def confined_assembly(threads=2):
    """Random balls in a fixed box, inflated by 25 % (solid fraction 0.36 -> 0.70) and
    relaxed to equilibrium: a jammed, stressed assembly.  Frictional between balls,
    frictionless on the walls (so the walls carry normal tractions only)."""
    box = G.Box((0, 0, 0), (0.02, 0.02, 0.02))
    spec = G.generate(box, [G.SizeGroup.uniform("a", 1e-3, 1.4e-3, 0.6), G.SizeGroup.fixed("b", 1.6e-3, 0.4)],
                      0.64, seed=5)
    m = seepdem.Model(threads=threads)
    for name in spec.group_names:
        sel = spec.select(name)
        m.add_balls(spec.positions[sel], 1.25 * spec.radii[sel], 2600.0, group=name)
    m.add_box_walls(box.lo, box.hi)
    m.set_contact(seepdem.LinearContact(kn=1e4, friction=0.3))
    for name in spec.group_names:
        m.set_contact(seepdem.LinearContact(kn=1e4, friction=0.0), between=(name, "wall"))
    m.local_damping = 0.7
    m.dt = 0.5 * m.critical_timestep()
    res = M.cycle_until(m, M.ForceRatioCriterion(1e-4), interval=500, max_steps=40_000)
    assert res.converged
    return m, box


def test_love_weber_stress_matches_wall_stresses():
    m, box = confined_assembly()
    sig = M.stress(m, volume=box.volume)
    area = 0.02 * 0.02
    for ax, a in enumerate("xyz"):
        wall = 0.5 * (m.walls[a + "max"].force[ax] - m.walls[a + "min"].force[ax]) / area   # compression > 0
        assert wall > 1e4
        assert sig[ax, ax] == pytest.approx(wall, rel=0.03)
    assert np.allclose(sig, sig.T, atol=1e-3 * np.trace(sig))        # symmetric at equilibrium
    # the region form (V = sum V_p / (1 - n)) over the whole box agrees with the box volume
    reg = M.BoxRegion(box.lo, box.hi)
    assert np.allclose(reg.stress(m), sig, rtol=0.03, atol=0.01 * np.trace(sig))
    # partial stresses of the groups add up to the total
    parts = M.stress(m, volume=box.volume, group="a") + M.stress(m, volume=box.volume, group="b")
    assert np.allclose(parts, sig, rtol=1e-10, atol=1e-9 * np.trace(sig))
    # a grid of regions gives one tensor each; the mean of the interior ones is the same order
    grid = M.region_grid(box.lo, box.hi, (2, 2, 2), kind="box")
    s = grid.stress(m)
    assert s.shape == (2, 2, 2, 3, 3)
    assert 0.5 * np.trace(sig) < np.mean(np.trace(s, axis1=3, axis2=4)) < 1.5 * np.trace(sig)
    with pytest.raises(ValueError, match="volume="):
        M.stress(m)


def test_stress_of_a_compressed_lattice_is_analytic():
    """Simple cubic lattice, spacing a, every contact compressed to f = kn (2r - a): one
    x-contact per ball and unit cell a^3, so sigma_xx = f a / a^3 = f / a^2 (isotropic)."""
    r, kn = 1e-3, 1e4
    a = 2 * r * (1 - 1e-3)
    x, rad, _ = cubic_lattice(6, r, spacing=a)
    m = seepdem.Model(threads=1)
    m.add_balls(x, rad, 2600.0)
    m.set_contact(seepdem.LinearContact(kn=kn, friction=0.3))
    inner = M.BoxRegion((2 * a,) * 3, (4 * a,) * 3)   # 8 centres; V = sum V_p / (1 - n) = 8 a^3 exactly
    sig = inner.stress(m)
    f = kn * (2 * r - a)
    assert sig[0, 0] == pytest.approx(f / a**2, rel=1e-9)
    assert np.allclose(np.diag(sig), sig[0, 0]) and abs(sig[0, 1]) < 1e-9 * sig[0, 0]
    assert M.coordination_number(m, inner) == 6.0
    assert M.coordination_number(m) == pytest.approx(2 * 3 * 6 * 6 * 5 / 216)
    assert inner.coordination_number(m, mechanical=True) == 6.0


def test_coordination_walls_and_rattlers():
    m = seepdem.Model(threads=1)
    m.add_balls([[0, 0, 0.00099], [0.00199, 0, 0.00099], [0.01, 0.01, 0.005]], 1e-3)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.set_contact(seepdem.LinearContact(kn=1e3))
    assert M.coordination_number(m) == pytest.approx(2 / 3)
    assert M.coordination_number(m, walls=True) == pytest.approx(4 / 3)
    assert M.coordination_number(m, walls=True, mechanical=True) == 2.0
    assert list(M.contact_counts(m, walls=True)[m.index_of([0, 1, 2])]) == [2, 2, 0]


def test_displacements_follow_ids_and_groups():
    m = seepdem.Model(threads=1)
    a = m.add_balls([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]], 1e-3, group="small")
    b = m.add_balls([[0, 0.01, 0]], 2e-3, group="big")
    d = M.Displacements(m)
    x = np.array(m.balls.position)
    shift = np.zeros_like(x)
    shift[m.index_of(a)] = [[1e-4, 0, 0], [0, 3e-4, 0], [0, 0, 2e-4]]
    shift[m.index_of(b)] = [0, 0, -5e-4]
    m.balls.position = x + shift
    assert d.mean("small") == pytest.approx(2e-4) and d.max("small") == pytest.approx(3e-4)
    assert d.mean("big") == pytest.approx(5e-4)
    assert d.mean() == pytest.approx((1 + 3 + 2 + 5) * 1e-4 / 4)
    m.delete_balls([a[1]])
    assert d.max("small") == pytest.approx(2e-4) and len(d.magnitudes("small")) == 2
    ids, u = d.vectors("big")
    assert ids.tolist() == b.tolist() and np.allclose(u, [[0, 0, -5e-4]])
    assert d.stats()["small"] == pytest.approx({"mean": 1.5e-4, "max": 2e-4})
    assert d.stats()["big"] == pytest.approx({"mean": d.mean("big"), "max": d.max("big")})
    new = m.add_balls([[0.05, 0, 0]], 1e-3, group="small")               # not in the reference
    assert len(d.magnitudes("small")) == 2 and new[0] not in d.vectors()[0]
    d.reset()
    assert d.max() == 0.0 and len(d.magnitudes()) == 4


def test_mass_tracker_conserves_mass_exactly():
    m = seepdem.Model(threads=1)
    ids = m.add_balls(np.column_stack([np.arange(10) * 0.01, np.zeros(10), np.zeros(10)]),
                      np.linspace(1e-3, 2e-3, 10), 2650.0, group="fine")
    m.add_balls([[0, 0.05, 0]], 5e-3, 2650.0, group="coarse")
    t = M.MassTracker(m)
    init = dict(t.initial)
    m.delete_balls(ids[[1, 4, 7]])
    rem, lost = t.remaining(), t.lost()
    for g in ("fine", "coarse"):
        assert rem[g] + lost[g] == init[g]
    assert lost["coarse"] == 0.0 and lost["fine"] > 0
    assert t.fraction_remaining()["coarse"] == 1.0
    assert M.group_mass(m) == rem


def test_displacement_criterion_over_a_window():
    m = seepdem.Model(threads=1)
    ids = m.add_balls([[0, 0, 0]], 1e-3, group="small")
    m.set_contact(seepdem.LinearContact(kn=1e3))
    m.dt = 1e-5
    m.balls.velocity = [[1e-3, 0, 0]]          # 1e-8 m per step: 1e-4 m per 10,000 steps
    crit = M.DisplacementCriterion("small", tol=1e-5, window=10_000)
    res = M.cycle_until(m, crit, interval=1000, max_steps=30_000)
    assert not res.converged and res.steps == 30_000
    assert crit.increment == pytest.approx(1e-4, rel=1e-6)
    m.balls.velocity = [[0, 0, 0]]             # at rest: the increment drops below tol
    res = M.cycle_until(m, crit, interval=1000, max_steps=30_000)
    assert res.converged
    # the first check whose 10,000-step-old sample is from after the stop (or close enough: < 1e-5 m)
    assert 9_000 <= res.steps <= 10_000
    assert len(crit.history) <= 12
    with pytest.raises(KeyError, match="'nope'"):
        M.DisplacementCriterion("nope")(m)
    with pytest.raises(ValueError, match="window = 0"):
        M.DisplacementCriterion(window=0)
    assert m.index_of(ids)[0] == 0


def test_force_ratio_criterion_and_cycle_until():
    m = seepdem.Model(threads=1)
    m.add_wall("floor", [0, 0, 0], [0, 0, 1])
    m.add_balls([[0, 0, 1.2e-3]], 1e-3)
    m.set_contact(seepdem.LinearContact(kn=1e4, damping_normal=0.3))
    m.gravity = (0, 0, -9.81)
    m.local_damping = 0.7
    m.dt = 0.2 * m.critical_timestep()
    assert math.isinf(M.unbalanced_force_ratio(m))                         # falling: no contacts
    crit = M.ForceRatioCriterion(1e-5)
    res = M.cycle_until(m, [crit], interval=500, max_steps=200_000)
    assert res.converged and crit.value < 1e-5
    assert res.steps % 500 == 0 and res.checks == res.steps // 500
    assert M.unbalanced_force_ratio(m, "max") < 1e-5


def test_recorder_columns_and_csv(tmp_path):
    """The goaf monitoring (10 layers x 9 points of porosity, group displacements, a wall)
    sampled every 1,000 steps (its overhead is measured by benchmarks/bench_lab.py)."""
    box = G.Box((0, 0, 0), (0.1, 0.05, 0.05))
    spec = G.generate(box, [G.SizeGroup.fixed("small", 1e-3, 0.1), G.SizeGroup.fixed("medium", 3e-3, 0.2),
                            G.SizeGroup.fixed("big", 5e-3, 0.7)], 0.6, seed=1)
    m = seepdem.Model(threads=2)
    spec.add_to(m, walls=True)
    m.set_contact(seepdem.LinearContact(kn=1e5, friction=0.5, damping_normal=0.2))
    m.gravity = (0, 0, -9.81)
    m.dt = 0.5 * m.critical_timestep()
    grid = M.region_grid(box.lo, box.hi, (3, 3, 10))
    disp = M.Displacements(m)
    rec = M.Recorder(m, interval=1000)
    rec.add("porosity", grid.porosity)
    rec.add("disp", lambda mm: disp.stats())                 # group -> {mean, max}
    rec.add("roof_z", lambda mm: mm.walls["zmax"].position[2])
    rec.cycle(2500)
    assert len(rec) == 2 and rec["step"].tolist() == [1000.0, 2000.0]
    assert rec["time"] == pytest.approx([1000 * m.dt, 2000 * m.dt])
    assert rec["porosity"].shape == (2, 3, 3, 10)
    assert "porosity[2,1,9]" in rec.columns and len(rec.names) == 2 + 90 + 6 + 1
    assert np.all(rec["disp.small.max"] >= rec["disp.small.mean"])
    assert rec["disp.small.mean"][1] > rec["disp.small.mean"][0] > 0
    assert rec.seconds_sampling > 0 and rec.seconds_cycling > 0
    rec.cycle(500)                                 # reaches step 3000: one more sample
    assert len(rec) == 3
    assert rec["disp.big.mean"][-1] == pytest.approx(disp.mean("big"), rel=1e-12)
    assert rec["roof_z"][-1] == box.hi[2]
    path = rec.to_csv(tmp_path / "ts.csv")
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == rec.names and len(rows) == 4
    assert float(rows[2][rec.names.index("porosity[1,1,5]")]) == rec["porosity"][1, 1, 1, 5]
    with pytest.raises(RuntimeError, match="before the first sample"):
        rec.add("late", lambda mm: 0.0)
    with pytest.raises(ValueError, match="interval = 0"):
        M.Recorder(m, interval=0)
    with pytest.raises(ValueError, match="name = 'time'"):
        M.Recorder(m).add("time", lambda mm: 0.0)


def test_region_arguments_are_checked():
    with pytest.raises(ValueError, match=r"SphereRegion.radius = -1"):
        M.SphereRegion((0, 0, 0), -1)
    with pytest.raises(ValueError, match=r"BoxRegion: hi = \[1.0, 0.0, 1.0\] must exceed"):
        M.BoxRegion((0, 0, 0), (1, 0, 1))
    with pytest.raises(ValueError, match=r"shape = \(3, 0, 2\)"):
        M.region_grid((0, 0, 0), (1, 1, 1), (3, 0, 2))
    with pytest.raises(ValueError, match="kind = 'cube'"):
        M.region_grid((0, 0, 0), (1, 1, 1), (1, 1, 1), kind="cube")
    with pytest.raises(TypeError, match="source"):
        M.porosity([1, 2], M.SphereRegion((0, 0, 0), 1))
