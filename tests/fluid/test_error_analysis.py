"""The goaf study's error analysis (METHOD.md Study G, issue 5): simulated superficial velocity and
Di Felice drag against Darcy/Kozeny–Carman/Di Felice theory, for the centre, corrected-centre and
exact-volume porosity methods. A reduced set of R and porosity in a smaller box (12 d × 12 d × 24 d)
than the module's full table (20 d × 20 d × 40 d, R 1…20, porosity 0.1…0.6)."""

import csv

import numpy as np
import pytest

from seepdem.validation import error_analysis as ea

RATIOS = (1.0, 2.0, 5.0, 10.0)
POROSITIES = (0.1, 0.2, 0.4, 0.6)
BOX = dict(width_d=12.0, length_d=24.0)


@pytest.fixture(scope="module")
def table():
    rows = ea.error_table(RATIOS, POROSITIES, **BOX)
    return {(r.ratio, r.target_porosity, r.method): r for r in rows}


def _err(row):
    return max(abs(row.velocity_error), abs(row.drag_error))


def test_lattice_porosity_and_pairwise_overlaps():
    shape, lo, hi = ea.box_for_ratio(2.0, **BOX)
    for phi in (0.1, 0.35, 0.6):
        pk = ea.lattice_packing(lo, hi, phi, seed=7)
        assert abs(pk.porosity - phi) < 2e-3
        assert np.all(pk.radii == ea.RADIUS)
        assert (pk.overlap_volume > 0) == (phi < 0.47)
    # reproducible from the seed, different for another seed
    a = ea.lattice_packing(lo, hi, 0.3, seed=3)
    b = ea.lattice_packing(lo, hi, 0.3, seed=3)
    c = ea.lattice_packing(lo, hi, 0.3, seed=4)
    np.testing.assert_array_equal(a.centers, b.centers)
    assert a.centers.shape != c.centers.shape or not np.array_equal(a.centers, c.centers)
    # perfect-lattice formula: touching spheres s = 1/2 give 1 − π/6
    assert ea.lattice_solid_fraction(0.5) == pytest.approx(np.pi / 6, rel=1e-14)
    assert ea.lattice_ratio(1 - np.pi / 6) == pytest.approx(0.5, rel=1e-10)
    # jitter large enough for three spheres to share a point is refused
    with pytest.raises(ValueError, match="three spheres"):
        ea.lattice_packing(lo, hi, 0.1, seed=1, jitter=0.15)


def test_table_has_every_case(table):
    assert len(table) == len(RATIOS) * len(POROSITIES) * len(ea.METHODS)
    for row in table.values():
        assert abs(row.porosity - row.target_porosity) < 2e-3
        assert np.isfinite(row.velocity_error) and np.isfinite(row.drag_error)
        assert row.velocity_theory > 0 and row.drag_theory > 0


def test_centre_method_shows_the_study_pattern(table):
    """Centre method: the error grows as R falls and as porosity falls."""
    # pooled over the porosities (single cells of a 12 d box are noisy, so not every neighbouring
    # pair of R is ordered for every seed): R = 1 worst, R <= 2 worse than R >= 5, R = 2 worse than 10
    by_r = [np.mean([_err(table[(R, p, "centre")]) for p in POROSITIES]) for R in RATIOS]
    assert by_r[0] > 3 * max(by_r[1:])
    assert np.mean(by_r[:2]) > 2 * np.mean(by_r[2:])
    assert by_r[1] > by_r[3]
    # pooled over R: porosity 0.1 worst, porosity <= 0.2 worse than >= 0.4
    by_p = [np.mean([_err(table[(R, p, "centre")]) for R in RATIOS]) for p in POROSITIES]
    assert by_p[0] > max(by_p[1:])
    assert np.mean(by_p[:2]) > 2 * np.mean(by_p[2:])
    assert by_p[0] > 0.5                      # tens of per cent and more at porosity 0.1
    assert _err(table[(1.0, 0.1, "centre")]) > 1.0   # over 100 % at R = 1, porosity 0.1
    # the exact method beats the centre method wherever the centre method is off by > 5 %
    for (R, p, m), row in table.items():
        if m == "centre" and _err(row) > 0.05:
            assert _err(table[(R, p, "exact")]) < _err(row)


def test_correction_factor_restores_the_mean_porosity(table):
    for R in RATIOS:
        for p in POROSITIES:
            row = table[(R, p, "centre+correction")]
            assert row.cell_porosity_mean == pytest.approx(row.porosity, abs=0.01)
            assert abs(row.velocity_error_mean) < 0.05
    # the remaining error is scatter: it stays large at R = 1
    assert _err(table[(1.0, 0.2, "centre+correction")]) > 0.2


def test_exact_method_within_5_percent(table):
    for R in RATIOS:
        if R < 2:
            continue
        for p in POROSITIES:
            if p < 0.2:
                continue
            row = table[(R, p, "exact")]
            assert abs(row.velocity_error) < 0.05, row
            assert abs(row.drag_error) < 0.05, row


def test_r1_error_is_cell_to_cell_scatter(table):
    """At R = 1 the exact method conserves the mean porosity, so none of its error comes from
    the mean: all of it is the cell-to-cell porosity scatter."""
    for p in POROSITIES:
        row = table[(1.0, p, "exact")]
        assert abs(row.cell_porosity_mean - row.porosity) < 2e-3
        assert abs(row.velocity_error_mean) < 0.02 and abs(row.drag_error_mean) < 0.02
        assert row.cell_porosity_std > 0.01
        assert row.velocity_error_scatter == pytest.approx(row.velocity_error - row.velocity_error_mean)
        assert row.cell_porosity_std > table[(5.0, p, "exact")].cell_porosity_std


def test_writers(table, tmp_path):
    rows = list(table.values())
    path = ea.write_csv(rows, tmp_path / "err.csv")
    with path.open() as fh:
        got = list(csv.DictReader(fh))
    assert len(got) == len(rows)
    assert {"ratio", "porosity", "method", "velocity_error", "drag_error", "cell_porosity_std",
            "velocity_error_scatter", "drag_error_scatter"} <= set(got[0])
    md = ea.write_markdown(rows, tmp_path / "err.md").read_text()
    assert md.count("\n") == len(rows) + 2
    assert "| exact |" in md and "| centre+correction |" in md
