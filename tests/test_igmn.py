"""The IGMN estimator against direct computation (issue 2, acceptance 1-3)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.stats import chi2, multivariate_normal

from sb3_qigmn import IGMN
from sb3_qigmn.igmn import all_finite
from sb3_qigmn.reference import NaiveIGMN

DIM = 6

OPTION_SETS = {
    "paper": {},
    "alpha": {"alpha_dims": [4, 5], "alpha": 0.3},
    "novelty-subset": {"novelty_dims": [0, 1, 2, 3]},
    "pd-tight": {"min_shrink": 0.5},
    "impute": {"missing_covariance": "impute"},
    "impute-alpha": {"missing_covariance": "impute", "alpha_dims": [4, 5], "alpha": 0.3},
    "q-learning": {
        "missing_covariance": "impute",
        "alpha_dims": [4, 5],
        "alpha": 0.3,
        "novelty_dims": [0, 1, 2, 3],
        "posterior_dims": [0, 1, 2, 3],
    },
    "posterior-subset": {"posterior_dims": [1, 2, 5]},
    # alpha dims that are not one contiguous block take the boolean-mask path instead of the slice
    "alpha-split": {"alpha_dims": [1, 5], "alpha": 0.3},
}


def _stream(seed: int, n: int = 500, missing: bool = False) -> np.ndarray:
    """Points around three centres; with ``missing``, half the rows lose one of the last two dims."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=4.0, size=(3, DIM))
    X = centres[rng.integers(3, size=n)] + rng.normal(size=(n, DIM))
    if missing:
        rows = np.flatnonzero(rng.random(n) < 0.5)
        X[rows, rng.choice([4, 5], size=len(rows))] = np.nan
    return X


def _twin_models(options: dict, **kw) -> tuple[IGMN, NaiveIGMN]:
    # IGMN updates the covariance at the smallest of the dims' rates: the reference's covariance_rate="min".
    naive = NaiveIGMN(DIM, 1.5, beta=0.05, covariance_rate="min", **options, **kw)
    return IGMN(DIM, 1.5, beta=0.05, **options, **kw), naive


def _assert_spd(prec: np.ndarray) -> None:
    assert np.all(np.isfinite(prec))
    np.testing.assert_array_equal(prec, np.swapaxes(prec, 1, 2))
    np.linalg.cholesky(prec)  # raises LinAlgError unless positive definite


# ---------------------------------------------------------------------------
# 1. Exactness against the covariance-form recursion with explicit inverses
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("missing", [False, True], ids=["complete", "missing"])
@pytest.mark.parametrize("name", list(OPTION_SETS))
def test_precision_and_log_det_match_explicit_recursion(name: str, missing: bool) -> None:
    fast, naive = _twin_models(OPTION_SETS[name])
    for t, x in enumerate(_stream(seed=hash(name) % 1000, missing=missing)):
        fast.learn(x)
        naive.learn(x)
        assert fast.n_components_ == naive.n_components_, f"component count diverged at step {t}"
        if t % 50 == 49:  # check along the way, not only at the end
            np.testing.assert_allclose(fast.precisions_, np.linalg.inv(naive.covariances_), rtol=1e-8, atol=1e-12)
    assert fast.n_components_ >= 3, "the stream should exercise several components"
    np.testing.assert_allclose(fast.precisions_, np.linalg.inv(naive.covariances_), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(fast.log_det_covariances_, np.linalg.slogdet(naive.covariances_)[1], rtol=1e-8)
    np.testing.assert_allclose(fast.means_, naive.means_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(fast.sp_, naive.sp_, rtol=1e-10)
    assert fast.n_pd_clipped_ == naive.n_pd_clipped_


@pytest.mark.parametrize(
    "arrays",
    [
        [np.arange(6.0)],
        [np.array([1.0, np.nan])],
        [np.array([np.inf, -np.inf])],  # the sum is NaN
        [np.full(3, 1e308)],  # finite entries whose sum overflows: the exact test decides
        [np.zeros((2, 3), np.float32), np.array([np.inf], np.float32)],
        [np.full(2, 3e38, np.float32), np.ones(1, np.float32)],  # float32 overflow, all finite
        [np.empty(0)],
    ],
)
# The fast path's one sum may overflow (or meet inf - inf) by design, and numpy warns when it does; an
# np.errstate around it would cost microseconds on every step, so the warning is expected here.
@pytest.mark.filterwarnings("ignore:overflow encountered in reduce:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered in reduce:RuntimeWarning")
def test_all_finite_matches_isfinite(arrays: list[np.ndarray]) -> None:
    assert all_finite(*arrays) == all(np.isfinite(a).all() for a in arrays)


def test_paper_stream_exercises_the_pd_rule() -> None:
    """The recursion goes indefinite in practice; the rule must fire and agree with the reference."""
    fast, naive = _twin_models({})
    for x in _stream(seed=3):
        fast.learn(x)
        naive.learn(x)
    assert fast.n_pd_clipped_ > 0
    _assert_spd(fast.precisions_)


def test_uniform_fast_path_equals_general_path() -> None:
    """The collapsed single-outer-product update equals the two Sherman-Morrison steps."""
    from sb3_qigmn.igmn import _mahalanobis, _update_precisions, _update_precisions_uniform

    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, DIM, DIM))
    prec = np.linalg.inv(A @ np.swapaxes(A, 1, 2) + np.eye(DIM))
    log_det = -np.linalg.slogdet(prec)[1]
    diff = rng.normal(scale=2.0, size=(4, DIM))
    w = np.array([0.5, 0.3, 0.05, 0.45])
    rate = np.repeat(w[:, None], DIM, axis=1)
    d2, lam_e = _mahalanobis(diff, prec)
    got = list(_update_precisions_uniform(prec, log_det, lam_e, d2, w, 0.1))
    want = _update_precisions(prec, log_det, diff, rate, rate, 0.1)
    if got[2] is None:  # documented: None when no component was clipped
        got[2] = np.zeros(len(w), dtype=bool)
    for g, h in zip(got, want):
        np.testing.assert_allclose(g, h, rtol=1e-10, atol=1e-12)
    assert got[2].any()  # the PD rule fires here (w = 0.5, d2 large)


def test_recall_one_component_is_the_exact_gaussian_conditional() -> None:
    fast, naive = IGMN(DIM, 2.0, max_components=1), NaiveIGMN(DIM, 2.0, max_components=1)
    rng = np.random.default_rng(1)
    L = rng.normal(size=(DIM, DIM))
    for x in rng.multivariate_normal(np.arange(DIM), L @ L.T + np.eye(DIM), size=300):
        fast.learn(x)
        naive.learn(x)
    C, mu = naive.covariances_[0], naive.means_[0]
    for n_in in (1, 3, 5):
        X = rng.normal(size=(7, n_in)) + mu[:n_in]
        mean, cov = fast.recall(X, return_cov=True)
        gain = C[n_in:, :n_in] @ np.linalg.inv(C[:n_in, :n_in])
        want_mean = mu[n_in:] + (X - mu[:n_in]) @ gain.T
        want_cov = C[n_in:, n_in:] - gain @ C[:n_in, n_in:]
        np.testing.assert_allclose(mean, want_mean, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(cov, np.broadcast_to(want_cov, cov.shape), rtol=1e-8, atol=1e-10)
        # Without the covariance, one component takes a 2-D product (acting's route): the same conditional,
        # bit for bit the stacked route's on the same rows (the zoo entries' training returns depend on those
        # bits). One row alone is the exact conditional too, and the same bits as that row given 2-D; it is
        # not compared bit for bit with the row inside a batch of 7: OpenBLAS's small-matrix kernels
        # (AVX-512 CPUs) sum a one-row product in another order than a 7-row one, 1 ulp apart.
        assert np.array_equal(fast.recall(X), mean)
        one = fast.recall(X[0])
        np.testing.assert_allclose(one, want_mean[0], rtol=1e-8, atol=1e-10)
        assert one.shape == (DIM - n_in,) and np.array_equal(one, fast.recall(X[:1])[0])


def test_one_component_learns_and_recalls_without_the_input_marginal() -> None:
    """At the cap of one component, the novelty distance and the posterior decide nothing, so learn skips
    them and recall builds no input-marginal precision (an I x I matrix: a fifth of a Q-learning step at
    I = 500). The results are still the exact conditional, on Q-learning's rows (one target observed); a
    model with room for a second component still runs the novelty test and creates it."""
    rows, test_s, _ = _half_missing_regression(n=400)
    sigma = np.r_[np.full(4, 2.0), 10.0, 10.0]
    fast, naive = IGMN(6, sigma, max_components=1), NaiveIGMN(6, sigma, max_components=1)
    for row in rows:
        fast.recall(row[:4])  # the target's bootstrap, as QIGMN recalls before it learns
        fast.learn(row)
        naive.learn(row)
    assert fast._recall_cache is not None and fast._recall_cache[4][2] is None  # no marginal was built
    C, mu = naive.covariances_[0], naive.means_[0]
    gain = C[4:, :4] @ np.linalg.inv(C[:4, :4])
    np.testing.assert_allclose(fast.recall(test_s), mu[4:] + (test_s - mu[:4]) @ gain.T, rtol=1e-8, atol=1e-8)
    roomy = IGMN(6, sigma, beta=0.1, max_components=2)
    roomy.learn(rows[0])
    roomy.recall(rows[1, :4])
    far = rows[1].copy()
    far[:4] += 100.0  # far outside the first component: novel
    roomy.learn(far)
    assert roomy.n_components_ == 2


def _exact_posteriors_and_conditionals(naive: NaiveIGMN, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Posteriors from the input marginal (scipy) and each component's conditional mean of the targets,
    (K,) and (K, T), from the reference's covariances, for inputs ``row`` (the first ``len(row)`` dims)."""
    n_in, C, mu = len(row), naive.covariances_, naive.means_
    dens = np.array([multivariate_normal(mu[k, :n_in], C[k, :n_in, :n_in]).pdf(row) for k in range(len(mu))])
    post = dens * naive.sp_ / np.sum(dens * naive.sp_)
    conds = np.array([
        mu[k, n_in:] + C[k, n_in:, :n_in] @ np.linalg.solve(C[k, :n_in, :n_in], row - mu[k, :n_in])
        for k in range(len(mu))
    ])
    return post, conds


def test_recall_several_components_is_posterior_weighted_exact_conditional() -> None:
    fast, naive = _twin_models({})
    for x in _stream(seed=5):
        fast.learn(x)
        naive.learn(x)
    K, n_in = fast.n_components_, 4
    assert K >= 3
    rng = np.random.default_rng(2)
    X = naive.means_[rng.integers(K, size=5), :n_in] + rng.normal(scale=0.5, size=(5, n_in))
    mean, cov = fast.recall(X, n_inputs=n_in, return_cov=True)
    C = naive.covariances_
    for row, m, c in zip(X, mean, cov):
        post, conds = _exact_posteriors_and_conditionals(naive, row)
        covs = [
            C[k, n_in:, n_in:] - C[k, n_in:, :n_in] @ np.linalg.solve(C[k, :n_in, :n_in], C[k, :n_in, n_in:])
            for k in range(K)
        ]
        want = sum(p * x_t for p, x_t in zip(post, conds))
        want_cov = sum(p * (S + np.outer(x_t, x_t)) for p, x_t, S in zip(post, conds, covs)) - np.outer(want, want)
        np.testing.assert_allclose(m, want, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(c, want_cov, rtol=1e-7, atol=1e-10)


def _exact_mixture_conditional(naive: NaiveIGMN, row: np.ndarray) -> np.ndarray:
    """The posterior-weighted Gaussian conditional mean, from the reference's covariances and scipy."""
    post, conds = _exact_posteriors_and_conditionals(naive, row)
    return post @ conds


def _trained_twins() -> tuple[IGMN, NaiveIGMN]:
    """Both models after the same stream of three clusters (several components)."""
    fast, naive = _twin_models({})
    for x in _stream(seed=8):
        fast.learn(x)
        naive.learn(x)
    assert fast.n_components_ >= 3
    return fast, naive


@pytest.mark.parametrize("n_in", [1, 3, 5])
def test_batched_recall_of_several_components_is_each_rows_exact_conditional(n_in: int) -> None:
    """A batch of rows (the compiled pass over rows and components, as the planner's grid recalls it):
    every row is its own posterior-weighted exact conditional, rows near and far from the components."""
    fast, naive = _trained_twins()
    rng = np.random.default_rng(4)
    near = naive.means_[rng.integers(fast.n_components_, size=150), :n_in] + rng.normal(size=(150, n_in))
    X = np.concatenate([near, rng.normal(scale=12.0, size=(50, n_in))])
    got = fast.recall(X, n_inputs=n_in)
    assert got.shape == (200, DIM - n_in)
    for row, m in zip(X, got):
        np.testing.assert_allclose(m, _exact_mixture_conditional(naive, row), rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("n_in", [1, 3, 4, 5])  # 5, 3, 2 and 1 targets
def test_one_row_recall_after_an_update_is_the_exact_conditional(n_in: int) -> None:
    """One row on new parameters takes the single-row route (no cached terms); the next builds the terms."""
    fast, naive = _trained_twins()
    rng = np.random.default_rng(3)
    for row in naive.means_[rng.integers(fast.n_components_, size=4), :n_in] + rng.normal(scale=0.5, size=(4, n_in)):
        fast.means_ = fast.means_.copy()  # new parameter arrays, as after an update
        first = fast.recall(row)
        assert fast._recall_cache is None or fast._recall_cache[1] is not fast.means_  # no terms were built
        second = fast.recall(row)
        assert fast._recall_cache[1] is fast.means_  # the second recall on the same parameters built them
        want = _exact_mixture_conditional(naive, row)
        np.testing.assert_allclose(first, want, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(second, want, rtol=1e-8, atol=1e-10)


def test_a_pickle_without_the_single_row_record_loads_and_recalls() -> None:
    """An IGMN pickled before the single-row route has no ``_row_route_params``; it loads and recalls."""
    fast, naive = _twin_models({})
    for x in _stream(seed=8):
        fast.learn(x)
        naive.learn(x)
    state = fast.__getstate__()
    del state["_row_route_params"]
    old = IGMN.__new__(IGMN)
    old.__setstate__(state)
    row = naive.means_[0, :4] + 0.1
    np.testing.assert_allclose(old.recall(row), _exact_mixture_conditional(naive, row), rtol=1e-8, atol=1e-10)


def test_one_row_recall_falls_back_to_the_terms_when_the_target_block_fails_cholesky(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fast, naive = _twin_models({})
    for x in _stream(seed=8):
        fast.learn(x)
        naive.learn(x)
    row = naive.means_[0, :4] + 0.1

    def failing_cholesky(a: np.ndarray) -> np.ndarray:
        raise np.linalg.LinAlgError("not positive definite")

    monkeypatch.setattr(np.linalg, "cholesky", failing_cholesky)
    fast.means_ = fast.means_.copy()
    np.testing.assert_allclose(fast.recall(row), _exact_mixture_conditional(naive, row), rtol=1e-8, atol=1e-10)
    assert fast._recall_cache[1] is fast.means_  # the fallback built the terms


@pytest.mark.parametrize("with_nan", [False, True])
def test_posteriors_match_scipy_multivariate_normal(with_nan: bool) -> None:
    fast, naive = _twin_models({})
    for x in _stream(seed=7):
        fast.learn(x)
        naive.learn(x)
    rng = np.random.default_rng(3)
    X = fast.means_[rng.integers(fast.n_components_, size=6)] + rng.normal(size=(6, DIM))
    if with_nan:
        X[::2, 5] = np.nan
        X[1::2, [0, 2]] = np.nan
    C, mu, prior = naive.covariances_, naive.means_, naive.sp_ / naive.sp_.sum()
    resp = fast.predict_proba(X)
    for row, r in zip(X, resp):
        o = ~np.isnan(row)
        dens = np.array([multivariate_normal(mu[k, o], C[k][np.ix_(o, o)]).logpdf(row[o]) for k in range(len(mu))])
        lj = dens + np.log(prior)
        np.testing.assert_allclose(r, np.exp(lj - np.logaddexp.reduce(lj)), rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(fast.score_samples(row[None])[0], np.logaddexp.reduce(lj), rtol=1e-10)


def test_novelty_threshold_is_chi2_ppf() -> None:
    """A point just inside chi2_{D,1-beta} updates, just outside creates (one unit-variance component)."""
    beta = 0.1
    radius = np.sqrt(chi2.ppf(1 - beta, DIM))
    for scale, created in ((0.999, False), (1.001, True)):
        m = IGMN(DIM, 1.0, beta=beta)
        m.learn(np.zeros(DIM))
        m.learn(np.r_[radius * scale, np.zeros(DIM - 1)])
        assert (m.n_components_ == 2) is created


def test_novelty_on_subset_uses_its_degrees_of_freedom() -> None:
    m = IGMN(DIM, 1.0, beta=0.1, novelty_dims=[0, 1])
    m.learn(np.zeros(DIM))
    far_in_ignored_dims = np.r_[0.0, 0.0, 50.0, 50.0, 50.0, 50.0]
    m.learn(far_in_ignored_dims)
    assert m.n_components_ == 1
    m.learn(np.r_[np.sqrt(chi2.ppf(0.9, 2)) * 1.5, 0, 0, 0, 0, 0])
    assert m.n_components_ == 2


# ---------------------------------------------------------------------------
# Missing entries
# ---------------------------------------------------------------------------
def test_missing_entry_does_not_move_its_mean() -> None:
    m = IGMN(3, 1.0, beta=1e-6, missing_covariance="keep")
    m.partial_fit([[0.0, 0.0, 0.0], [0.5, -0.5, 1.0], [0.2, 0.1, -0.4]])
    before = m.means_.copy()
    var_before = np.linalg.inv(m.precisions_[0])[2, 2]
    m.learn([1.0, 1.0, np.nan])
    assert m.means_[0, 2] == before[0, 2]
    assert m.means_[0, 0] != before[0, 0]
    var_after = np.linalg.inv(m.precisions_[0])[2, 2]
    np.testing.assert_allclose(var_after, var_before, rtol=1e-12)


def test_new_component_fills_missing_with_conditional_mean() -> None:
    m = IGMN(2, 1.0, beta=0.5, max_components=None, mean_ini=[0.0, 7.0])
    m.learn([0.0, np.nan])
    np.testing.assert_allclose(m.means_[0], [0.0, 7.0])  # empty model: mean_ini
    m.learn([5.0, np.nan])  # novel: conditional mean of x1 given x0 = 5 from component 0
    assert m.n_components_ == 2
    np.testing.assert_allclose(m.means_[1, 1], 7.0)  # independent dims: conditional mean is mu_1


# ---------------------------------------------------------------------------
# 2. Statistical recovery
# ---------------------------------------------------------------------------
def test_single_gaussian_stream_recovers_mean_and_covariance() -> None:
    rng = np.random.default_rng(11)
    L = rng.normal(size=(4, 4))
    C = L @ L.T + np.eye(4)
    mu = np.array([3.0, -2.0, 0.5, 10.0])
    X = rng.multivariate_normal(mu, C, size=5000)
    m = IGMN(4, 2.0 * np.sqrt(np.diag(C)), beta=1e-6).partial_fit(X)
    assert m.n_components_ == 1
    est_cov = np.linalg.inv(m.precisions_[0])
    # The mean recursion with w = 1/sp is the running sample mean.
    np.testing.assert_allclose(m.means_[0], X.mean(axis=0), rtol=1e-10)
    assert np.all(np.abs(m.means_[0] - mu) <= 4 * np.sqrt(np.diag(C) / 5000))  # 4 standard errors
    np.testing.assert_allclose(est_cov, np.cov(X.T, bias=True), atol=0.01 * np.abs(C).max())
    np.testing.assert_allclose(est_cov, C, atol=0.06 * np.abs(C).max())


def test_three_separated_gaussians_give_three_components() -> None:
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 10.0]])
    X = np.concatenate([rng.normal(size=(2000, 3)) + c for c in centres])
    rng.shuffle(X)
    m = IGMN(3, 3.0, beta=1e-5).partial_fit(X)
    assert m.n_components_ == 3
    order = [int(np.argmin(np.linalg.norm(m.means_ - c, axis=1))) for c in centres]
    assert sorted(order) == [0, 1, 2]
    np.testing.assert_allclose(m.means_[order], centres, atol=0.1)
    np.testing.assert_allclose(m.priors_[order], [1 / 3] * 3, atol=0.01)


# ---------------------------------------------------------------------------
# 3. Properties: positive definite and finite, whatever the stream
# ---------------------------------------------------------------------------
@st.composite
def _streams(draw: st.DrawFn) -> tuple[dict, np.ndarray]:
    scale = 10.0 ** draw(st.integers(-6, 6))
    dim = draw(st.integers(1, 5))
    n = draw(st.integers(2, 300))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["gauss", "constant-dim", "repeated", "outliers", "clusters"]))
    X = rng.normal(size=(n, dim)) * scale
    if kind == "constant-dim":
        X[:, draw(st.integers(0, dim - 1))] = 3.0 * scale
    elif kind == "repeated":
        X[:] = X[0]
    elif kind == "outliers":
        X[rng.random(n) < 0.05] *= 1e4
    elif kind == "clusters":
        X += rng.integers(-3, 4, size=(n, 1)) * 20.0 * scale
    if draw(st.booleans()) and dim > 1:
        X[rng.random((n, dim)) < 0.2] = np.nan
        X[np.isnan(X).all(axis=1), 0] = scale
    sigma_scale = scale * 10.0 ** draw(st.integers(-2, 2))
    options = {
        "sigma_ini": sigma_scale,
        "beta": draw(st.sampled_from([1e-6, 0.01, 0.1, 0.5, 1.0])),
        "max_components": draw(st.sampled_from([None, 1, 5])),
    }
    if dim > 1 and draw(st.booleans()):
        options["alpha_dims"] = [dim - 1]
        options["alpha"] = draw(st.sampled_from([0.0, 0.05, 0.5, 0.99]))
    return {"dim": dim, **options}, X


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_streams())
def test_precisions_stay_spd_and_finite(case: tuple[dict, np.ndarray]) -> None:
    options, X = case
    m = IGMN(**options)
    worst = 1.0  # worst sensitivity of a step: lambda_max(before) / lambda_min(after), over components
    for x in X:
        before = m.precisions_
        m.learn(x)
        k = len(before)  # no pruning here: old components keep their index
        if k:
            growth = np.linalg.eigvalsh(before).max(1) / np.linalg.eigvalsh(m.precisions_[:k]).min(1)
            worst = max(worst, float(growth.max()), float(np.linalg.cond(m.precisions_).max()))
    _assert_spd(m.precisions_)
    assert np.all(np.isfinite(m.means_)) and np.all(np.isfinite(m.log_det_covariances_))
    # The tracked log-determinant stays consistent with the precision it belongs to, up to the
    # rounding a rank-one step carries: ~ eps * lambda_max(before) / lambda_min(after) per update
    # (an outlier absorbed into a capped component shrinks the precision by 1 + w d2 in one step).
    tol = 1e-6 + 1e-14 * worst * len(X)
    assert np.all(np.abs(-np.linalg.slogdet(m.precisions_)[1] - m.log_det_covariances_) <= tol)
    x_in = np.nan_to_num(X[-3:, :1], nan=0.0)
    if options["dim"] > 1:
        mean, cov = m.recall(x_in, return_cov=True)
        assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))


def test_hundred_thousand_updates_stay_spd() -> None:
    """1e5 updates mixing repeated points, a constant dim, tiny scales and a fixed rate that collapses variance."""
    rng = np.random.default_rng(0)
    n = 100_000
    X = rng.normal(size=(n, 4)) * 1e-6
    X[:, 1] = 2e-6  # constant dimension
    X[50_000:] = X[50_000]  # then the same point 50,000 times
    m = IGMN(4, 1e-6, beta=0.01, alpha_dims=[3], alpha=0.5, max_components=8)
    m.partial_fit(X)
    _assert_spd(m.precisions_)
    assert np.all(np.isfinite(m.log_det_covariances_))
    # The variance floor is what holds the collapsing dims: precision bounded by 1/(floor * sigma^2).
    assert np.einsum("kii->ki", m.precisions_).max() <= 1.0 / (m.variance_floor * 1e-12) * (1 + 1e-9)


# ---------------------------------------------------------------------------
# Caps, pruning, validation, pickling
# ---------------------------------------------------------------------------
def test_max_components_caps_memory() -> None:
    X = np.arange(40.0).reshape(20, 2) * 100  # every point novel
    assert IGMN(2, 1.0).partial_fit(X).n_components_ == 20
    m = IGMN(2, 1.0, max_components=4).partial_fit(X)
    assert m.n_components_ == 4 and m.n_created_ == 4


def test_pruning_removes_old_weak_components() -> None:
    rng = np.random.default_rng(0)
    X = np.vstack([[50.0, 50.0], rng.normal(size=(200, 2))])  # one outlier, then a cluster
    kept = IGMN(2, 1.0, beta=1e-4).partial_fit(X)
    pruned = IGMN(2, 1.0, beta=1e-4, v_min=20, sp_min=2.0).partial_fit(X)
    assert np.any(np.linalg.norm(kept.means_ - 50.0, axis=1) < 1e-9)
    assert not np.any(np.linalg.norm(pruned.means_ - 50.0, axis=1) < 1e-9)
    assert pruned.n_pruned_ >= 1 and pruned.n_components_ == kept.n_components_ - pruned.n_pruned_


def _state(m: IGMN) -> bytes:
    return pickle.dumps(m)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros(DIM + 1), "shape"),
        (np.zeros((2, DIM)), "shape"),
        (np.r_[np.inf, np.zeros(DIM - 1)], "inf"),
        (np.full(DIM, np.nan), "all NaN"),
    ],
)
def test_bad_rows_raise_and_leave_model_unchanged(bad: np.ndarray, match: str) -> None:
    m = IGMN(DIM, 1.0).partial_fit(_stream(seed=1, n=30))
    before = _state(m)
    with pytest.raises(ValueError, match=match):
        m.learn(bad)
    assert _state(m) == before


def test_bad_batch_is_rejected_before_any_row_is_learned() -> None:
    m = IGMN(DIM, 1.0).partial_fit(_stream(seed=1, n=30))
    before = _state(m)
    X = _stream(seed=2, n=10)
    X[7, 2] = -np.inf
    with pytest.raises(ValueError, match="inf in rows \\[7\\]"):
        m.partial_fit(X)
    assert _state(m) == before


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"beta": 0.0}, "beta"),
        ({"beta": 1.5}, "beta"),
        ({"sigma_ini": 0.0}, "sigma_ini"),
        ({"sigma_ini": [1.0] * (DIM - 1)}, "sigma_ini"),
        ({"sigma_ini": -1.0}, "sigma_ini"),
        ({"alpha": 1.0, "alpha_dims": [5]}, "alpha"),
        ({"alpha_dims": [DIM]}, "alpha_dims"),
        ({"novelty_dims": [0, 0]}, "repeated"),
        ({"missing_covariance": "zero"}, "missing_covariance"),
        ({"missing_covariance": "mean"}, "missing_covariance"),
        ({"v_min": 5}, "sp_min"),
        ({"max_components": 0}, "max_components"),
    ],
)
def test_bad_parameters_raise(kwargs: dict, match: str) -> None:
    params = {"dim": DIM, "sigma_ini": 1.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        IGMN(**params)


def test_bad_mutated_hyperparameter_is_caught_at_learn() -> None:
    m = IGMN(DIM, 1.0, alpha_dims=[5]).partial_fit(_stream(seed=1, n=10))
    before = _state(m)
    m.alpha = 1.2
    with pytest.raises(ValueError, match="alpha"):
        m.learn(np.zeros(DIM))
    m.alpha = 0.1
    m.beta = 0.0
    with pytest.raises(ValueError, match="beta"):
        m.learn(np.zeros(DIM))
    m.beta = 0.1
    assert _state(m) == before


@pytest.mark.parametrize(
    ("x_in", "n_inputs", "match"),
    [(np.zeros(DIM), None, "n_inputs"), (np.zeros(3), 2, "expected n_inputs"), (np.array([np.nan, 0.0]), None, "NaN")],
)
def test_bad_recall_input(x_in: np.ndarray, n_inputs: int | None, match: str) -> None:
    m = IGMN(DIM, 1.0).partial_fit(_stream(seed=1, n=10))
    with pytest.raises(ValueError, match=match):
        m.recall(x_in, n_inputs=n_inputs)


def test_recall_of_empty_model_is_the_prior() -> None:
    m = IGMN(3, [1.0, 2.0, 3.0], mean_ini=[0.0, 5.0, -1.0])
    mean, cov = m.recall([0.3], return_cov=True)
    np.testing.assert_allclose(mean, [5.0, -1.0])
    np.testing.assert_allclose(cov, np.diag([4.0, 9.0]))


def test_pickle_round_trip_is_exact_and_can_keep_learning() -> None:
    X = _stream(seed=4)
    m = IGMN(DIM, 1.5, beta=0.05, alpha_dims=[5], alpha=0.2).partial_fit(X[:250])
    clone = pickle.loads(pickle.dumps(m))
    np.testing.assert_array_equal(clone.recall(X[:5, :4]), m.recall(X[:5, :4]))
    m.partial_fit(X[250:])
    clone.partial_fit(X[250:])
    np.testing.assert_array_equal(clone.precisions_, m.precisions_)


def test_recall_cache_follows_every_update() -> None:
    """Recall terms are cached between updates; a learn, a creation or a prune must refresh them."""
    X = _stream(seed=6)
    m = IGMN(DIM, 1.5, beta=0.05, v_min=30, sp_min=1.5)
    m.partial_fit(X[:100])
    changed = 0
    for x in X[100:160]:
        first = m.recall(X[:3, :4])
        m.learn(x)
        fresh = pickle.loads(pickle.dumps(m))  # pickling drops the cache
        np.testing.assert_array_equal(m.recall(X[:3, :4]), fresh.recall(X[:3, :4]))
        changed += not np.array_equal(first, fresh.recall(X[:3, :4]))
    assert changed > 30  # most updates move the recalled values, so a stale cache would show
    assert m.n_pruned_ > 0 and m.n_created_ > m.n_components_


def _half_missing_regression(seed: int = 0, n: int = 5000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows [s (4), y_0, y_1] with y_a linear in s and only one y observed per row (the Q-learning pattern)."""
    rng = np.random.default_rng(seed)
    W = np.array([[1.0, -2.0, 0.5, 3.0], [-1.0, 2.0, -0.5, -3.0]])
    S = rng.normal(size=(n, 4))
    rows = np.full((n, 6), np.nan)
    rows[:, :4] = S
    taken = rng.integers(2, size=n)
    rows[np.arange(n), 4 + taken] = (S @ W.T + 10.0 + rng.normal(scale=0.1, size=(n, 2)))[np.arange(n), taken]
    test_s = rng.normal(size=(200, 4))
    return rows, test_s, test_s @ W.T + 10.0


@pytest.mark.parametrize(("options", "max_rmse"), [({"missing_covariance": "impute"}, 0.35)])
def test_imputation_recovers_the_regression_of_missing_targets(options: dict, max_rmse: float) -> None:
    """Targets observed half the time: "impute" keeps both regressions (target std ~3.8)."""
    rows, test_s, truth = _half_missing_regression()
    m = IGMN(6, np.r_[np.full(4, 2.0), 10.0, 10.0], beta=1e-9, max_components=1, **options).partial_fit(rows)
    rmse = np.sqrt(np.mean((m.recall(test_s) - truth) ** 2, axis=0))
    assert np.all(rmse < max_rmse), rmse


@pytest.mark.parametrize("options", [{"missing_covariance": "keep"}])
def test_rules_that_lose_the_regression_of_missing_targets(options: dict) -> None:
    """Why "impute" exists: "keep" shrinks the regression (RMSE > 0.45)."""
    rows, test_s, truth = _half_missing_regression()
    m = IGMN(6, np.r_[np.full(4, 2.0), 10.0, 10.0], beta=1e-9, max_components=1, **options).partial_fit(rows)
    rmse = np.sqrt(np.mean((m.recall(test_s) - truth) ** 2, axis=0))
    assert np.any(rmse > 0.45), rmse


def test_rounding_guard_repairs_an_indefinite_precision() -> None:
    """Rounding at cond ~1e14 can leave an eigenvalue below zero; the guard restores PD and log|C|."""
    from sb3_qigmn.igmn import _repair_indefinite

    rng = np.random.default_rng(0)
    Q = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    good = Q @ np.diag([1.0, 2.0, 3.0, 4.0]) @ Q.T
    bad = Q @ np.diag([-1e-12, 2.0, 3.0, 4.0]) @ Q.T
    prec = np.stack([good, bad])
    log_det = np.array([-np.log(24.0), 0.0])
    fixed, fixed_log_det, repaired = _repair_indefinite(prec, log_det)
    assert repaired.tolist() == [False, True]
    np.testing.assert_array_equal(fixed[0], good)
    np.linalg.cholesky(fixed)
    # the rule: eigenvalues clipped to >= 1e-12 of the largest (4), log|C| = -sum log(eigenvalues)
    np.testing.assert_allclose(np.linalg.eigvalsh(fixed[1])[1:], [2.0, 3.0, 4.0], rtol=1e-9)
    np.testing.assert_allclose(fixed_log_det, [-np.log(24.0), -np.log(4e-12 * 24.0)], rtol=1e-9)


def test_rounding_guard_does_not_trust_a_cholesky_that_succeeds_on_an_indefinite_matrix() -> None:
    """At cond ~1e18 Cholesky can succeed although an eigenvalue is negative (seen on MountainCar)."""
    from sb3_qigmn.igmn import _repair_indefinite

    Q = np.linalg.qr(np.random.default_rng(0).normal(size=(5, 5)))[0]
    bad = Q @ np.diag([1.6e7, 3.0, 1.0, 0.5, -1.2e-11]) @ Q.T
    bad = 0.5 * (bad + bad.T)
    np.linalg.cholesky(bad)  # the premise: the factorisation alone does not see the problem
    assert np.linalg.eigvalsh(bad)[0] < 0
    fixed, fixed_log_det, repaired = _repair_indefinite(bad[None], np.zeros(1))
    assert repaired.tolist() == [True]
    eig = np.linalg.eigvalsh(fixed[0])
    assert eig[0] >= 1e-12 * eig[-1] * (1 - 1e-6)
    np.testing.assert_allclose(fixed_log_det[0], -np.linalg.slogdet(fixed[0])[1], rtol=1e-6)


def test_learn_repairs_a_component_that_rounding_broke() -> None:
    m = IGMN(4, 1.0, beta=1e-6)
    m.partial_fit(np.random.default_rng(0).normal(size=(50, 4)))
    Q = np.linalg.qr(np.random.default_rng(1).normal(size=(4, 4)))[0]
    # As if rounding had broken a component whose exact precision has eigenvalues (1e-13, 1, 1, 1):
    # the tracked log|C| is the exact one, the stored matrix lost its smallest eigenvalue's sign.
    m.precisions_ = (Q @ np.diag([-1e-13, 1.0, 1.0, 1.0]) @ Q.T)[None]
    m.log_det_covariances_ = np.array([-np.log(1e-13)])
    m.learn(np.zeros(4))
    assert m.n_repaired_ == 1
    _assert_spd(m.precisions_)
    assert np.all(np.isfinite(m.recall(np.zeros((3, 2)))))


def test_above_16_dims_the_guard_repairs_within_dim_updates() -> None:
    """At D=20 the guard runs every 20 updates (amortized O(D^2)): a broken component is repaired by then."""
    dim = 20
    rng = np.random.default_rng(0)
    m = IGMN(dim, 1.0, beta=1e-6, max_components=1)
    m.partial_fit(rng.normal(size=(50, dim)))
    eig = np.r_[-1e-13, np.ones(dim - 1)]
    Q = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
    m.precisions_ = (Q @ np.diag(eig) @ Q.T)[None]
    m.log_det_covariances_ = np.array([-np.log(1e-13)])
    for _ in range(dim):
        m.learn(0.01 * rng.normal(size=dim))
    assert m.n_repaired_ >= 1
    _assert_spd(m.precisions_)
    assert m._guard_period == dim and IGMN(16, 1.0)._guard_period == 1


@given(
    log_eig=st.lists(st.floats(-35.0, 35.0), min_size=2, max_size=12),
    seed=st.integers(0, 2**31 - 1),
)
@settings(max_examples=200, deadline=None)
def test_pd_certificate_only_skips_well_conditioned_precisions(log_eig: list[float], seed: int) -> None:
    """Components the log-det certificate lets skip Cholesky have lambda_min(D^-1/2 Lam D^-1/2) >= 1e-10."""
    from sb3_qigmn.igmn import _uncertified

    dim = len(log_eig)
    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.normal(size=(dim, dim)))[0]
    scale = np.exp(rng.uniform(-10, 10, size=dim))
    prec = scale[:, None] * (Q @ np.diag(np.exp(log_eig)) @ Q.T) * scale[None, :]
    prec = 0.5 * (prec + prec.T)
    log_det_cov = -(np.sum(log_eig) + 2.0 * np.sum(np.log(scale)))  # exact, not from the matrix
    diag = np.diag(prec)
    certified = not _uncertified(prec[None], np.array([log_det_cov]))[0]
    unit = prec / np.sqrt(np.outer(diag, diag))
    lam_min = np.linalg.eigvalsh(unit)[0]
    if certified:
        assert lam_min >= 1e-10 * (1 - 1e-6), lam_min
        np.linalg.cholesky(prec)
    # and a matrix with a non-positive diagonal entry is never certified
    for entry in (-abs(diag[0]), 0.0, np.nan):
        bad = prec.copy()
        bad[0, 0] = entry
        assert _uncertified(bad[None], np.array([log_det_cov]))[0]


def test_partial_updates_of_far_components_keep_cache_and_reference_exact() -> None:
    """Updates skip components with posterior < 1e-16; recall terms are patched, not recomputed."""
    rng = np.random.default_rng(9)
    far = np.r_[np.zeros(DIM - 2), 40.0, 40.0]
    X = np.vstack([rng.normal(size=(5, DIM)), rng.normal(size=(5, DIM)) + far, rng.normal(size=(200, DIM))])
    fast, naive = IGMN(DIM, 1.5, beta=1e-3), NaiveIGMN(DIM, 1.5, beta=1e-3)
    for x in X:
        fast.recall(x[:4])  # keep a fresh cache so the patching path runs
        fast.learn(x)
        naive.learn(x)
        fresh = pickle.loads(pickle.dumps(fast))
        np.testing.assert_array_equal(fast.recall(X[:6, :4]), fresh.recall(X[:6, :4]))
    assert fast.n_components_ >= 2
    assert fast.v_[-1] == naive.v_[-1]  # ages advance for skipped components too
    np.testing.assert_allclose(fast.precisions_, np.linalg.inv(naive.covariances_), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(fast.means_, naive.means_, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("shape", [(4,), (1, 4), (3, 2, 2)])
def test_all_finite_on_views_and_dtypes(dtype: type, shape: tuple[int, ...]) -> None:
    """all_finite (a compiled sum, then the exact test) says what np.isfinite(...).all() says, overflow included."""
    rng = np.random.default_rng(0)
    for bad in (None, np.nan, np.inf, -np.inf, "overflow"):
        a = rng.standard_normal(shape).astype(dtype)
        if bad == "overflow":  # finite entries whose sum overflows: must still count as finite
            a.flat[:] = np.finfo(dtype).max
        elif bad is not None:
            a.flat[-1] = bad
        view = a.T  # a non-contiguous view takes the same path
        for arr in (a, view):
            assert all_finite(arr) == bool(np.isfinite(arr).all())
            assert all_finite(arr, np.ones(2)) == bool(np.isfinite(arr).all())


def test_guard_summary_against_direct_computation() -> None:
    """The compiled guard pass: the variance floor's test and the finiteness sum, as numpy computes them."""
    from sb3_qigmn.igmn import _guard_summary

    rng = np.random.default_rng(1)
    prec = rng.standard_normal((3, 5, 5))
    prec = prec @ np.swapaxes(prec, 1, 2) + 5 * np.eye(5)
    log_det, delta_mu = rng.standard_normal(3), rng.standard_normal((3, 5))
    bound = np.full(5, 1e3)
    exceeds, total = _guard_summary(prec, log_det, delta_mu, bound)
    assert not exceeds
    assert total == pytest.approx(prec.sum() + log_det.sum() + delta_mu.sum(), rel=1e-12)
    bound[3] = prec[1, 3, 3] * (1 - 1e-12)  # one diagonal entry just above its bound
    assert _guard_summary(prec, log_det, delta_mu, bound)[0]
    bad = delta_mu.copy()
    bad[2, 4] = np.nan
    assert np.isnan(_guard_summary(prec, log_det, bad, np.full(5, 1e3))[1])
