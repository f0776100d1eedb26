"""Distance transforms: DRA (thesis Algorithm 4) against SciPy's exact EDT."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from monoexplore.explore.config import DistanceMethod
from monoexplore.explore.distance import (
    DRA_MAX_RELATIVE_ERROR,
    DistanceMaps,
    dra_reference,
    edt_fast,
    edt_reference,
)


def brute_force(features: np.ndarray) -> np.ndarray:
    fr, fc = np.nonzero(features)
    r, c = np.indices(features.shape)
    d2 = (r[..., None] - fr) ** 2 + (c[..., None] - fc) ** 2
    return np.sqrt(d2.min(axis=-1))


def test_relative_error_bound_value() -> None:
    # chamfer(1, sqrt 2) / Euclid is largest at the direction (1, sqrt(2) - 1)
    assert abs(DRA_MAX_RELATIVE_ERROR - 0.0824) < 1e-4


def test_single_feature_is_exact() -> None:
    f = np.zeros((9, 13), dtype=bool)
    f[4, 6] = True
    np.testing.assert_allclose(dra_reference(f), brute_force(f))
    np.testing.assert_allclose(edt_reference(f), brute_force(f))


def test_known_dra_overestimate_is_caught() -> None:
    """Two-pass DRA can miss the nearest feature: it must then stay within its bound."""
    f = np.zeros((12, 12), dtype=bool)
    f[6, 0] = f[7, 0] = f[9, 1] = True
    exact, dra = brute_force(f), dra_reference(f)
    assert (dra - exact).max() > 0.9  # found by search: 0.92 cells too far somewhere
    assert (dra >= exact - 1e-12).all()
    assert (dra <= exact * (1 + DRA_MAX_RELATIVE_ERROR) + 1e-9).all()


@given(arrays(bool, st.tuples(st.integers(1, 24), st.integers(1, 24)),
              elements=st.sampled_from([False, False, False, False, True])))
def test_dra_within_its_bound_of_the_exact_transform(f: np.ndarray) -> None:
    if not f.any():
        assert np.isinf(dra_reference(f)).all() and np.isinf(edt_reference(f)).all()
        return
    exact = brute_force(f)
    np.testing.assert_allclose(edt_reference(f), exact, atol=1e-9)
    np.testing.assert_allclose(edt_fast(f), exact, atol=1e-4)
    dra = dra_reference(f)
    assert (dra == 0)[f].all() and (dra > 0)[~f].all()
    assert (dra >= exact - 1e-9).all()  # it is the true distance to *some* feature
    assert (dra <= exact * (1 + DRA_MAX_RELATIVE_ERROR) + 1e-9).all()


def test_dra_error_on_sparse_random_grids_is_reported() -> None:
    rng = np.random.default_rng(3)
    worst_abs = worst_rel = 0.0
    for density in (0.003, 0.01, 0.05):
        f = rng.random((60, 60)) < density
        exact, dra = edt_reference(f), dra_reference(f)
        worst_abs = max(worst_abs, float((dra - exact).max()))
        m = exact > 0
        worst_rel = max(worst_rel, float(((dra - exact)[m] / exact[m]).max()))
    print(f"DRA max error: {worst_abs:.3f} cells, {100 * worst_rel:.2f} % of the distance")
    assert 0.0 < worst_rel <= DRA_MAX_RELATIVE_ERROR


def test_distance_maps_recompute_only_on_a_new_version() -> None:
    obst = np.zeros((10, 10), dtype=bool)
    obst[5, 5] = True
    unk = np.zeros((10, 10), dtype=bool)
    unk[0, :] = True
    dm = DistanceMaps(DistanceMethod.EDT, 0.1)
    assert dm.update(obst, unk, 1)
    assert not dm.update(obst, unk, 1)
    assert dm.recomputations == 1
    assert abs(dm.obstacle_m[5, 8] - 0.3) < 1e-6 and abs(dm.unknown_m[4, 0] - 0.4) < 1e-6
    dra = DistanceMaps(DistanceMethod.DRA, 0.1)
    dra.update(obst, unk, 1)
    np.testing.assert_allclose(dra.obstacle_m, dm.obstacle_m, atol=1e-6)
