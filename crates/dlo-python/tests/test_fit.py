"""dlo.fit against numpy.linalg.lstsq, a known Jacobian, and bad input."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import dlo


def samples(n, m, d, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, m)), rng.standard_normal((n, d))


def test_inverse_ls_equals_numpy_lstsq_on_well_conditioned_data():
    dR, dC = samples(600, 4, 30, seed=1)
    fit = dlo.fit(dR, dC)
    expected, *_ = np.linalg.lstsq(dC, dR, rcond=None)  # dC G^T = dR
    assert fit.G.shape == (4, 30)
    np.testing.assert_allclose(fit.G, expected.T, rtol=0, atol=1e-9 * np.abs(expected).max())
    assert fit.A is None
    assert fit.estimator == "inverse-ls"
    assert fit.report["samples"] == 600
    assert fit.report["rank"] == 30
    assert 1.0 < fit.report["condition_number"] < 10.0


def test_inverse_ls_is_numpys_minimum_norm_solution_on_rank_deficient_data():
    # dC of rank 5 in d = 24: many G fit, lstsq and dlo both pick the smallest.
    rng = np.random.default_rng(2)
    basis = np.linalg.qr(rng.standard_normal((24, 5)))[0].T  # 5 orthonormal rows
    dC = rng.standard_normal((400, 5)) @ basis
    dR = rng.standard_normal((400, 3))
    fit = dlo.fit(dR, dC)
    expected, _, rank, _ = np.linalg.lstsq(dC, dR, rcond=None)
    assert rank == 5 and fit.report["rank"] == 5
    np.testing.assert_allclose(fit.G, expected.T, rtol=0, atol=1e-9 * np.abs(expected).max())


def test_forward_ls_recovers_a_known_jacobian():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((18, 4))
    dR = rng.standard_normal((200, 4))
    dC = dR @ A.T
    fit = dlo.fit(dR, dC, estimator="forward-ls", damping=0.0)
    np.testing.assert_allclose(fit.A, A, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fit.G, np.linalg.pinv(A), rtol=0, atol=1e-9)
    assert fit.report["residual_rms"] < 1e-10


@pytest.mark.parametrize("estimator", dlo.ESTIMATORS)
def test_every_estimator_fits_a_linear_plant(estimator):
    rng = np.random.default_rng(4)
    A = rng.standard_normal((12, 3))
    dR = rng.standard_normal((300, 3))
    fit = dlo.fit(dR, dR @ A.T, estimator=estimator)
    assert fit.estimator == estimator
    assert fit.G.shape == (3, 12)
    # Every model maps the plant's own motions back to the increments that caused them.
    np.testing.assert_allclose(fit.G @ A, np.eye(3), atol=1e-3)


def test_fit_takes_lists_and_non_contiguous_arrays():
    dR, dC = samples(50, 2, 6, seed=5)
    a = dlo.fit(dR, dC).G
    b = dlo.fit(dR.tolist(), np.asfortranarray(dC)).G
    c = dlo.fit(np.ascontiguousarray(dR.T).T, np.hstack([dC, dC])[:, :6]).G
    assert np.array_equal(a, b)
    assert np.array_equal(a, c)


def test_fit_reads_c_ordered_arrays_in_place_and_any_other_layout_alike():
    # C-ordered float64 arrays are read in place; read-only, unaligned, byte-swapped
    # and integer arrays, and two views of one buffer, give the same model.
    dR, dC = samples(50, 2, 6, seed=5)
    expected = dlo.fit(dR, dC).G
    frozen = dC.copy()
    frozen.flags.writeable = False
    buffer = bytearray(dC.nbytes + 1)
    unaligned = np.frombuffer(buffer, dtype=np.float64, offset=1, count=dC.size)
    unaligned = unaligned.reshape(dC.shape)
    unaligned[...] = dC
    assert not unaligned.flags.aligned
    both = np.hstack([dR, dC])  # dR and dC as views of one array
    for r, c in [
        (dR, frozen),
        (dR, unaligned),
        (dR.astype(">f8"), dC.astype(">f8")),
        (both[:, :2], both[:, 2:]),
    ]:
        assert np.array_equal(dlo.fit(r, c).G, expected)
    ints = np.arange(100).reshape(50, 2) % 7
    assert np.array_equal(dlo.fit(ints, dC).G, dlo.fit(ints.astype(float), dC).G)


def test_fit_leaves_its_arrays_unchanged_and_shares_them_between_threads():
    # The arrays stay borrowed while the GIL is released; concurrent fits of the same
    # arrays borrow them together and agree.
    dR, dC = samples(2000, 4, 60, seed=8)
    before = (dR.copy(), dC.copy())
    expected = dlo.fit(dR, dC).G
    with ThreadPoolExecutor(max_workers=4) as pool:
        models = list(pool.map(lambda _: dlo.fit(dR, dC).G, range(8)))
    assert all(np.array_equal(g, expected) for g in models)
    assert np.array_equal(dR, before[0]) and np.array_equal(dC, before[1])
    assert dR.flags.writeable and dC.flags.writeable


def test_bad_input_raises_value_error_naming_the_field():
    dR, dC = samples(50, 2, 6, seed=6)
    dC[7, 4] = np.inf
    with pytest.raises(ValueError, match=r"`dC`\[7, 4\] = inf: must be finite"):
        dlo.fit(dR, dC)
    with pytest.raises(ValueError, match="`dR` has 50 rows and `dC` 49"):
        dlo.fit(dR, dC[:49])
    with pytest.raises(ValueError, match=r"`dR` has shape \(50,\): expected a 2-D array"):
        dlo.fit(dR[:, 0], dC)
    with pytest.raises(ValueError, match="`samples` = 0"):
        dlo.fit(np.zeros((0, 2)), np.zeros((0, 6)))
    dC = samples(50, 2, 6, seed=6)[1]
    with pytest.raises(ValueError, match="must be one of inverse-ls"):
        dlo.fit(dR, dC, estimator="least-magic")
    with pytest.raises(ValueError, match="unknown field `ridge`"):
        dlo.fit(dR, dC, estimator="forward-ls", ridge=1.0)
    with pytest.raises(ValueError, match="`rcond` = 5"):
        dlo.fit(dR, dC, rcond=5.0)


def test_a_non_finite_entry_is_named_ahead_of_every_other_error():
    # dR is checked first, then dC's first non-finite entry in row-major order, then
    # the estimator's options, whichever estimator reads them.
    dR, dC = samples(50, 2, 6, seed=9)
    dC[30, 1] = np.nan
    dC[31, 0] = -np.inf
    with pytest.raises(ValueError, match=r"`dC`\[30, 1\] = NaN: must be finite"):
        dlo.fit(dR, dC, rcond=5.0)
    for estimator in dlo.ESTIMATORS:
        with pytest.raises(ValueError, match=r"`dC`\[30, 1\] = NaN"):
            dlo.fit(dR, dC, estimator=estimator)
    last = samples(50, 2, 6, seed=9)[1]
    last[49, 5] = np.inf  # the last entry
    with pytest.raises(ValueError, match=r"`dC`\[49, 5\] = inf"):
        dlo.fit(dR, last)
    dR[40, 1] = np.inf
    with pytest.raises(ValueError, match=r"`dR`\[40, 1\] = inf"):
        dlo.fit(dR, dC)


def test_data_that_do_not_determine_a_model_raise_fit_error():
    dR = np.ones((40, 2))  # every increment parallel: rank 1 < 2
    dC = np.random.default_rng(7).standard_normal((40, 6))
    with pytest.raises(dlo.FitError, match="rank-deficient data: numerical rank 1 < required 2"):
        dlo.fit(dR, dC, estimator="forward-ls")
    with pytest.raises(dlo.FitError, match="not enough samples"):
        dlo.fit(dR[:1], dC[:1], estimator="forward-ls")
    assert issubclass(dlo.FitError, ValueError)


def test_mse_is_eq_2_13():
    c = np.zeros((2, 3))
    d = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    assert dlo.mse(c, d) == 2.5
    with pytest.raises(ValueError, match="`desired` has shape"):
        dlo.mse(c, d[:1])
