"""The structured fluid grid."""

import numpy as np
import pytest

from seepdem.fluid import grid as fg


def test_grid_by_counts_and_sizes():
    g = fg.make_grid([0, 0, 0], [0.1, 0.1, 0.2], shape=(2, 2, 4))
    np.testing.assert_allclose(g.spacing, [0.05, 0.05, 0.05])
    assert g.n_cells == 16 and g.cell_volume == pytest.approx(0.05**3)
    np.testing.assert_allclose(g.face_areas, [0.0025] * 3)
    g2 = fg.make_grid([0, 0, 0], [0.1, 0.1, 0.2], cell_size=0.05)
    assert g2.shape == (2, 2, 4)
    g3 = fg.make_grid([-1, 0, 2], [1, 3, 3], cell_size=(0.5, 1.0, 0.25))
    assert g3.shape == (4, 3, 4)
    np.testing.assert_allclose(g3.edges(0), [-1, -0.5, 0, 0.5, 1])
    np.testing.assert_allclose(g3.centers_1d(2), [2.125, 2.375, 2.625, 2.875])
    assert g3.centers().shape == (4, 3, 4, 3)
    assert g3.face_area("zmin") == pytest.approx(6.0)
    assert g3.face_shape("ymax") == (4, 4)
    assert g3.volume == pytest.approx(6.0)


def test_cell_index_and_errors():
    g = fg.make_grid([0, 0, 0], [1, 1, 1], shape=4)
    idx = g.cell_index([[0.1, 0.3, 0.99], [1.0, -0.2, 0.5]])
    np.testing.assert_array_equal(idx, [[0, 1, 3], [3, 0, 2]])
    assert g.flat_index([[0.1, 0.3, 0.99]])[0] == (0 * 4 + 1) * 4 + 3
    np.testing.assert_array_equal(g.contains([[0.5, 0.5, 0.5], [1.0, 0.5, 0.5]]), [True, False])
    with pytest.raises(ValueError, match="exactly one"):
        fg.make_grid([0, 0, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="hi"):
        fg.make_grid([0, 0, 0], [1, 0, 1], shape=2)
    with pytest.raises(ValueError, match="integers"):
        fg.make_grid([0, 0, 0], [1, 1, 1], shape=(2, 0, 2))
    with pytest.raises(ValueError, match="face"):
        fg.face_axis("top")
