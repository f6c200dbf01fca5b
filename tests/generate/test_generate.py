"""Specimen generation: porosity and group fractions, no overlaps (against brute force),
reproducibility, expansion, cylinder, grading curves, speed, refusals, deposition."""

import numpy as np
import pytest

import seepdem
from seepdem import generate as G

GOAF_GROUPS = [G.SizeGroup.fixed("small", 1e-3, 0.10), G.SizeGroup.fixed("medium", 3e-3, 0.20),
               G.SizeGroup.fixed("big", 5e-3, 0.70)]


def brute_max_overlap(x, r):
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    ov = r[:, None] + r[None, :] - d
    np.fill_diagonal(ov, -np.inf)
    return float(ov.max())


def check_targets(spec, porosity, groups):
    rep = spec.report
    assert abs(rep.porosity - porosity) <= 0.01
    vol = 4 / 3 * np.pi * spec.radii**3
    assert rep.porosity == pytest.approx(1 - vol.sum() / spec.container.volume, abs=1e-12)
    for g in groups:
        sel = spec.select(g.name)
        frac = vol[sel].sum() / vol.sum()
        assert abs(frac - g.fraction) <= 0.01, (g.name, frac)
        assert rep.groups[g.name].volume_fraction == pytest.approx(frac, abs=1e-12)
        assert rep.groups[g.name].count == sel.sum()
        assert spec.radii[sel].min() >= g.rmin and spec.radii[sel].max() <= g.rmax


def test_insertion_hits_porosity_and_fractions_without_overlaps():
    groups = [G.SizeGroup.fixed("small", 1e-3, 0.10), G.SizeGroup.fixed("medium", 2e-3, 0.20),
              G.SizeGroup.fixed("big", 3e-3, 0.70)]
    box = G.Box((0, 0, 0), (0.04, 0.04, 0.04))       # 13 big balls across: needs ~250 trials per ball
    spec = G.generate(box, groups, 0.6, seed=1, method="insertion")
    assert spec.report.method == "insertion"
    check_targets(spec, 0.6, groups)
    assert brute_max_overlap(spec.positions, spec.radii) <= 0.0          # RSI: nothing overlaps
    assert np.all(box.penetration(spec.positions, spec.radii) == 0.0)  # wholly inside
    assert spec.report.max_overlap == 0.0
    # largest first: the big balls are spread through the whole box, not crowded out
    big = spec.positions[spec.select("big")]
    assert np.all(np.ptp(big, axis=0) > 0.8 * (0.04 - 0.006))


def test_reproducible_with_seed_and_generator():
    box = G.Box((0, 0, 0), (0.03, 0.02, 0.02))
    a = G.generate(box, GOAF_GROUPS[:2] + [G.SizeGroup.fixed("big", 4e-3, 0.7)], 0.65, seed=7)
    b = G.generate(box, GOAF_GROUPS[:2] + [G.SizeGroup.fixed("big", 4e-3, 0.7)], 0.65,
                   seed=np.random.default_rng(7))
    c = G.generate(box, GOAF_GROUPS[:2] + [G.SizeGroup.fixed("big", 4e-3, 0.7)], 0.65, seed=8)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.radii, b.radii)
    assert not np.array_equal(a.positions, c.positions)


def test_goaf_grading_hits_its_targets():
    """The goaf specimen at 1/8 of its volume (0.1 x 0.05 x 0.05 m, ~2,700 balls); the full one
    (21,584 balls) is timed by benchmarks/bench_lab.py (no timed tests)."""
    box = G.Box((0, 0, 0), (0.1, 0.05, 0.05))
    spec = G.generate(box, GOAF_GROUPS, 0.6, seed=2)
    check_targets(spec, 0.6, GOAF_GROUPS)
    assert spec.report.groups["big"].count == round(0.7 * 0.4 * box.volume / (4 / 3 * np.pi * 5e-3**3))
    assert spec.report.max_overlap == 0.0


def check_max_overlap_against_brute_force(x, r):
    """max_overlap against every pair; returns each pair's overlap over its smaller radius."""
    ov, ratio = G.max_overlap(x, r)
    assert ov == pytest.approx(brute_max_overlap(x, r), rel=1e-12)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    rel = (r[:, None] + r[None] - d) / np.minimum(r[:, None], r[None])
    np.fill_diagonal(rel, -np.inf)
    assert ratio == pytest.approx(rel.max(), rel=1e-12)
    return rel


def test_max_overlap_against_brute_force(rng):
    x = rng.uniform(0, 0.01, (300, 3))
    r = rng.uniform(2e-4, 8e-4, 300)
    check_max_overlap_against_brute_force(x, r)
    assert G.max_overlap(x[:1], r[:1]) == (0.0, 0.0)


def test_max_overlap_of_a_wide_grading_against_brute_force(rng):
    # radii 0.1 .. 2 mm (ratio 20): the engine's size levels see every pair, fine and coarse,
    # and the pairs are those of the band grids
    x = rng.uniform(0, 0.02, (600, 3))
    r = np.exp(rng.uniform(np.log(1e-4), np.log(2e-3), 600))
    rel = check_max_overlap_against_brute_force(x, r)
    over, _ = G._touching_overlaps(x, r)
    pairs = G._overlap_pairs(x, r, x.min(axis=0) - r.max(), x.max(axis=0) + r.max())
    assert len(over) == len(pairs) == int(np.count_nonzero(np.triu(rel > 0, 1))) > 50


def test_expansion_reaches_dense_porosity():
    groups = [G.SizeGroup.uniform("a", 1.0e-3, 1.3e-3, 0.6), G.SizeGroup.fixed("b", 1.5e-3, 0.4)]
    box = G.Box((0, 0, 0), (0.016, 0.016, 0.016))
    # auto: insertion stalls (quickly, with a small trial budget), expansion takes over
    spec = G.generate(box, groups, 0.45, seed=3, threads=2, max_trials_per_ball=50)
    assert spec.report.method == "expansion"
    check_targets(spec, 0.45, groups)
    _, ratio = G.max_overlap(spec.positions, spec.radii, box)
    assert ratio <= 0.01 + 1e-12
    assert spec.report.max_overlap_ratio == pytest.approx(ratio)
    assert spec.report.relax_steps > 0
    with pytest.raises(ValueError, match="porosity = 0.45: random insertion stalled"):
        G.generate(box, groups, 0.45, seed=3, method="insertion", max_trials_per_ball=20)


def test_expansion_refuses_an_unreachable_porosity():
    box = G.Box((0, 0, 0), (0.012, 0.012, 0.012))
    with pytest.raises(ValueError, match=r"porosity = 0.28: after radius expansion .* largest overlap"):
        G.generate(box, [G.SizeGroup.fixed("a", 1e-3, 1.0)], 0.28, seed=1, method="expansion",
                   relax_steps=1000, threads=2)


def test_cylinder_positions_inside():
    cyl = G.Cylinder((0.05, 0.05), 0.02, 0.0, 0.04)
    groups = [G.SizeGroup.normal("fine", 1.0e-3, 0.2e-3, 0.3), G.SizeGroup.fixed("coarse", 2.5e-3, 0.7)]
    spec = G.generate(cyl, groups, 0.62, seed=4)
    check_targets(spec, 0.62, groups)
    rho = np.hypot(spec.positions[:, 0] - 0.05, spec.positions[:, 1] - 0.05)
    assert np.all(rho + spec.radii <= 0.02 + 1e-15)
    z, r = spec.positions[:, 2], spec.radii
    assert np.all(z - r >= 0) and np.all(z + r <= 0.04)
    assert spec.report.max_overlap == 0.0
    # the sampler is uniform over the disc of radius R - r: half the centres within (R - r)/sqrt(2)
    x = cyl.sample(np.random.default_rng(0), np.full(100_000, 1e-3))
    rho = np.hypot(x[:, 0] - 0.05, x[:, 1] - 0.05)
    assert rho.max() <= 0.019 and np.mean(rho < 0.019 / np.sqrt(2)) == pytest.approx(0.5, abs=0.005)
    assert np.mean(x[:, 2] < 0.02) == pytest.approx(0.5, abs=0.005)


def test_grading_curve_groups_and_generation():
    groups = G.grading_curve([1e-3, 2e-3, 3e-3, 4e-3], [0, 30, 30, 100])
    assert [g.name for g in groups] == ["d1-2", "d3-4"]           # the empty interval is dropped
    assert [g.fraction for g in groups] == pytest.approx([0.3, 0.7])
    assert (groups[1].rmin, groups[1].rmax) == (1.5e-3, 2e-3)
    spec = G.generate(G.Box((0, 0, 0), (0.025, 0.025, 0.025)), groups, 0.6, seed=5)
    check_targets(spec, 0.6, groups)
    with pytest.raises(ValueError, match=r"passing\[0\] = 5.0"):
        G.grading_curve([1e-3, 2e-3], [5, 100])
    with pytest.raises(ValueError, match=r"passing\[-1\] = 90.0"):
        G.grading_curve([1e-3, 2e-3], [0, 90])
    with pytest.raises(ValueError, match="strictly increasing"):
        G.grading_curve([2e-3, 1e-3], [0, 100])


@pytest.mark.parametrize("kwargs, match", [
    ({"groups": [G.SizeGroup.fixed("a", 1e-3, 0.5), G.SizeGroup.fixed("b", 2e-3, 0.4)]},
     r"sum to 0.9; the solid-volume fractions must sum to 1"),
    ({"porosity": 0.2}, r"porosity = 0.2: must lie in \[0.26, 1\)"),
    ({"porosity": 1.0}, r"porosity = 1.0: must lie in"),
    ({"porosity": 0.4, "method": "insertion"},
     r"porosity = 0.4: must lie in \[0.45, 1\) for method='insertion'"),
    ({"container": G.Box((0, 0, 0), (0.1, 0.1, 0.003))},
     r"container: the largest radius 0.002 m \(group 'b'\) needs a container at least 0.004 m across"),
    ({"container": G.Cylinder((0, 0), 0.0015, 0, 0.1)}, r"container: the largest radius 0.002 m"),
    ({"groups": [G.SizeGroup.fixed("a", 1e-3, 0.999999999), G.SizeGroup.fixed("tiny", 5e-3, 1e-9)]},
     r"groups\['tiny'\]: its fraction 1e-09 of the solid .* less than half a ball"),
    ({"groups": []}, r"groups: give at least one SizeGroup"),
    ({"groups": [G.SizeGroup.fixed("a", 1e-3, 0.5), G.SizeGroup.fixed("a", 2e-3, 0.5)]}, r"\['a'\] repeat"),
    ({"method": "magic"}, r"method = 'magic'"),
    ({"seed": -1}, r"seed = -1"),
    ({"max_balls": 10}, r"max_balls = 10"),
])
def test_impossible_requests_are_refused(kwargs, match):
    args = {"container": G.Box((0, 0, 0), (0.02, 0.02, 0.02)),
            "groups": [G.SizeGroup.fixed("a", 1e-3, 0.5), G.SizeGroup.fixed("b", 2e-3, 0.5)], "porosity": 0.7}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        G.generate(args.pop("container"), args.pop("groups"), args.pop("porosity"), **args)


def test_group_definitions_are_checked():
    with pytest.raises(ValueError, match=r"groups\['a'\]: rmax = 0.001 must be >= rmin = 0.002"):
        G.SizeGroup.uniform("a", 2e-3, 1e-3, 1.0)
    with pytest.raises(ValueError, match=r"groups\['a'\].fraction = 0: must lie in \(0.0, 1.0\]"):
        G.SizeGroup.fixed("a", 1e-3, 0)
    with pytest.raises(ValueError, match=r"groups\['a'\].radius = -1"):
        G.SizeGroup.fixed("a", -1, 1.0)
    with pytest.raises(ValueError, match="reserved for walls"):
        G.SizeGroup.fixed("wall", 1e-3, 1.0)
    with pytest.raises(ValueError, match=r"Box: hi = \[1.0, 1.0, 0.0\] must exceed"):
        G.Box((0, 0, 0), (1, 1, 0))
    g = G.SizeGroup.normal("n", 1e-3, 0.3e-3, 1.0)
    r = g.draw(np.random.default_rng(0), 20000)
    assert r.min() >= g.rmin and r.max() <= g.rmax and r.mean() == pytest.approx(1e-3, rel=0.01)
    assert g.mean_volume() == pytest.approx(np.mean(4 / 3 * np.pi * r**3), rel=0.01)
    u = G.SizeGroup.uniform("u", 1e-3, 2e-3, 1.0)
    ru = u.draw(np.random.default_rng(0), 20000)
    assert u.mean_volume() == pytest.approx(np.mean(4 / 3 * np.pi * ru**3), rel=0.01)


def test_add_specimen_to_model_by_group():
    box = G.Box((0, 0, 0), (0.02, 0.02, 0.02))
    groups = [G.SizeGroup.fixed("fine", 1e-3, 0.4), G.SizeGroup.fixed("coarse", 2e-3, 0.6)]
    spec = G.generate(box, groups, 0.7, seed=6)
    m = seepdem.Model(threads=1)
    ids = spec.add_to(m, density={"fine": 2000.0, "coarse": 3000.0}, walls=True)
    assert set(ids) == {"fine", "coarse"}
    assert len(m.balls) == len(spec)
    assert sorted(m.walls) == ["xmax", "xmin", "ymax", "ymin", "zmax", "zmin"]
    for name, rho in (("fine", 2000.0), ("coarse", 3000.0)):
        idx = m.index_of(ids[name])
        assert np.all(m.balls.group[idx] == m.group_index(name))
        assert np.allclose(m.balls.density[idx], rho)
        want = spec.positions[spec.select(name)][:, 0]
        assert np.allclose(np.sort(m.balls.position[idx][:, 0]), np.sort(want))
    with pytest.raises(ValueError, match="density: no value for group 'coarse'"):
        G.add_specimen(seepdem.Model(threads=1), spec, density={"fine": 1.0})


def test_deposit_settles_under_gravity():
    box = G.Box((0, 0, 0), (0.012, 0.012, 0.03))
    spec = G.generate(box, [G.SizeGroup.fixed("a", 1e-3, 1.0)], 0.85, seed=9)
    dep = G.deposit(spec, ratio=0.05, check_interval=2000, max_steps=120_000, threads=2)
    assert dep.report.method == "insertion+deposition"
    assert np.mean(dep.positions[:, 2]) < np.mean(spec.positions[:, 2]) - 0.003
    assert dep.report.porosity == pytest.approx(spec.report.porosity)
    bed = dep.report.extra["bed_height"]
    assert bed == pytest.approx(np.max(dep.positions[:, 2] + dep.radii))
    assert 0.3 < dep.report.extra["bed_porosity"] < 0.6
    assert dep.report.max_overlap_ratio < 0.05
    assert dep.report.extra["unbalanced_force_ratio"] < 0.05
    assert dep.report.relax_steps > np.sqrt(2 * 0.03 / 9.81) / 4e-6      # at least the free fall
