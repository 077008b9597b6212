"""Incremental Gaussian Mixture Network (IGMN), fast precision-matrix variant.

A pure-numpy implementation of section 3 of Pinto, "Fast Reinforcement
Learning with Incremental Gaussian Mixture Models" (``shared/paper``), i.e. the
FIGMN of Pinto & Engel (2015): an online Gaussian mixture that learns from a
single pass over a stream, creating components when a point is novel and
otherwise updating every component by its posterior.  Each component keeps its
*precision* matrix and log-determinant and updates both by exact rank-one
(Sherman-Morrison / matrix-determinant-lemma) steps, so ``learn`` never
inverts a ``dim x dim`` matrix and costs O(K dim^2).

This module must stay free of torch, gymnasium and stable-baselines3 imports:
it is a regression / density-estimation library of its own.

Equation numbers in comments refer to the paper's ``equation`` environments in
order of appearance: (1) Mahalanobis distance, (2) likelihood, (3) posterior,
(4) age, (5) sp, (6) error, (7) learning rate, (8) delta mu, (9) mean update,
(10) e*, (11) precision update (printed form, inexact, NOT used here),
(12) determinant update, (13) prior.

Covariance recursion
--------------------
For one data point with posterior ``p``, each component's covariance moves at one
rate ``w``: ``w = p / sp`` by eq. (7), or with ``alpha_dims`` the smallest of the
dims' rates (see "Mixed rates").  With ``e = x - mu`` (eq. 6, zero at a missing
entry), ``dmu = w e`` and ``e* = (1 - w) e`` (eqs. 8 and 10 at that rate), the
covariance moves to::

    C_new = S C S + a a^T - b b^T,     S = diag(sqrt(1 - w_i)),   a = sqrt(w) e*,   b = dmu

with ``w_i = w`` on every dim except a missing entry under
``missing_covariance="keep"``, where ``w_i = 0``.  For a fully observed row this
is the IGMN recursion ``(1 - w) C + w e* e*^T - dmu dmu^T``; at a missing entry the
cross terms with the observed entries decay by ``sqrt(1 - w)``, which keeps
``S C S`` positive definite.

The precision follows by one Sherman-Morrison update (``a``) and one
downdate (``b``), the log-determinant by the matrix-determinant lemma.  When
``S`` is the scalar ``sqrt(1 - w)`` (no entry kept at rate 0), ``a`` and ``b``
are both parallel to ``e`` and the two steps collapse to one outer product of
the ``Lam e`` already computed for eq. (1).

Positive-definiteness rule
--------------------------
The IGMN recursion is a downdate whenever ``w > 0.382`` (the first update
after creation has ``w = 1/2``) and then ``C_new`` is indefinite as soon as the
downdate factor ``1 - b^T (S C S + a a^T)^-1 b`` reaches 0 (``d2 >= 4`` at
``w = 1/2``).  Rule used here: the downdate vector ``b`` is shortened so that
this factor is at least ``min_shrink``; the factor is exactly the ratio by
which the downdate shrinks the variance along its worst direction, so no
direction shrinks by more than ``min_shrink`` in one step and the matrix stays
symmetric positive definite.  That holds in exact arithmetic; against rounding
at extreme condition numbers (diverging data), a rounding guard checks the
eigenvalues of every updated component that the tracked log-determinant cannot
certify and repairs a failing one (its eigenvalues clipped to at least 1e-12 of
the largest).  The certificate: for the unit-diagonal scaling
``R = D^-1/2 Lam D^-1/2`` (trace ``dim``), ``lambda_min(R) >= det(R) / dim^(dim-1)``;
positive definiteness is invariant to that scaling and safe in float64 when
``lambda_min(R)`` is far above ``dim * eps``, so components with the bound
above 1e-10 skip the check (the well-conditioned common case). The bound shrinks like
``dim^-dim``, so above 16 dims it no longer passes and the check (an O(D^3)
eigendecomposition) would run on every update; there the guard runs every ``dim``
updates instead, which costs O(D^2) per update on average, like the update itself.

Variance floor
--------------
Repeated identical values shrink the covariance towards zero: an update at the
component's mean scales it by ``1 - w`` (to ``1/n`` after ``n`` repeats at
``w = 1/sp``, geometrically while a constant ``alpha`` rate is the smallest).
When a component's conditional precision on dimension ``i`` exceeds
``1 / (variance_floor * sigma_ini_i^2)``, the component is rescaled along ``i``
(a diagonal congruence ``D Lam D``, exact in precision form) so that it equals
that bound.  The rule never fires on well-conditioned data.

Missing entries (NaN)
---------------------
Posteriors and the novelty test use the marginal over the observed entries.
Two covariance rules:

* ``"keep"`` (default; the paper's "null values do not update IGMN
  parameters"): the entry gets rate 0, so its mean and variance are untouched
  and its covariances with the observed entries decay by ``sqrt(1 - w)``.
* ``"impute"`` (online EM): the entry is filled, per component, with its
  conditional expectation given the observed entries,
  ``e_m = -Lam_mm^-1 Lam_mo e_o``.  The update is then an ordinary one with
  ``e~ = [e_o, e_m]``, and ``Lam e~ = [Sigma_oo^-1 e_o, 0]``, so it stays one
  exact rank-one step.  The missing entry's mean moves only by ``w e_m``,
  which leaves its conditional prediction given the observed entries
  unchanged: the unobserved value itself exerts no pull.  The E-step's
  covariance term ``w (1 - w) Cov(x_m | x_o)`` (with ``Cov = Lam_mm^-1``) is
  added on the missing block by a Woodbury step of size m, so the conditional
  variance of a missing entry does not collapse (without it, two Q-values
  imputed from each other become perfectly correlated).  Unlike "keep",
  this preserves the regression of a missing entry on the observed ones
  (measured in ``tests/test_igmn.py``).

A new component created from a vector with missing entries takes, for those
entries, the model's conditional mean given the observed ones (``mean_ini``
when the model is empty).

Mixed rates
-----------
With ``alpha_dims`` the dims of a component learn at two rates, ``p / sp``
(eq. 7) and ``p * alpha``.  Each mean keeps its own rate, but the covariance is
updated at the smallest of the dims' rates, as one rank-one step of the
recursion above.  The covariance (hence the regression slope of the Q-values on
the state, and the state representation) is then a long-run average while a
fast ``alpha`` moves only the Q means, as in a table of values with a shared
slope.  Scaling the covariance per dimension instead, by
``S = diag(sqrt(1 - w_i))``, would decay the cross terms at
``1 - sqrt((1 - w_i)(1 - w_j))`` while a positive-definite increment can only add
``sqrt(w_i w_j)`` of ``e_i e_j`` (Cauchy-Schwarz): with ``w_state = 1/sp -> 0`` the
state/Q cross-covariance, hence the regression of Q on the state, would fade
like ``sqrt(w_state / alpha)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any, Literal

import numba
import numpy as np
from scipy.stats import chi2

__all__ = ["IGMN"]

_LOG_2PI = float(np.log(2.0 * np.pi))
# Components with a smaller posterior are not recomputed by an update (their change is below float64
# resolution: w <= p, and p ~ exp(-d2 / 2) makes w d2 negligible too).
_MIN_POSTERIOR = 1e-16
# Lower bound on lambda_min of the unit-diagonal precision above which no Cholesky check is needed
# (five orders of magnitude above dim * eps for any dim this estimator is used at).
_LOG_PD_CERTIFICATE = float(np.log(1e-10))
# Above this dimension the certificate's bound (det R / D^(D-1)) is too loose to pass, so every update
# would pay an O(D^3) eigendecomposition: there the guard runs every ``dim`` updates instead (amortized
# O(D^2) per update, the cost of the update itself); at this size and below it runs on every update.
_GUARD_EVERY_UPDATE_UP_TO = 16
# The ufunc reductions behind ndarray.sum / max / min / any without their Python wrappers (the same
# reduction, bit for bit): these run on every learn and recall call, on arrays of a few dozen entries,
# where the wrapper costs more than the arithmetic.
_SUM = np.add.reduce
_MAX = np.maximum.reduce
_MIN = np.minimum.reduce
_ANY = np.logical_or.reduce
_ONE = np.ones(1)  # the posterior of a single component; read-only
_ONE.flags.writeable = False

MissingCovariance = Literal["keep", "impute"]


# --------------------------------------------------------------------------
# Small math steps (module level, one responsibility each)
# --------------------------------------------------------------------------
@lru_cache(maxsize=256)
def _novelty_threshold(beta: float, df: int) -> float:
    """Creation threshold ``chi2_{df, 1 - beta}`` of Algorithm 1, cached.

    ``scipy.stats.chi2.ppf`` costs tens of microseconds, more than a whole
    update, so the value is cached per ``(beta, df)``.
    """
    return float(chi2.ppf(1.0 - beta, df))


def is_finite_real(value: object) -> bool:
    """Whether ``value`` is a finite real scalar (Python or numpy int/float; ``bool`` is refused)."""
    return (
        isinstance(value, (float, int, np.floating, np.integer))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def all_finite(*arrays: np.ndarray) -> bool:
    """Whether every entry of every array is finite (``np.isfinite(a).all()`` for each).

    One reduction per array in the common case: a finite sum proves every entry finite, since NaN and
    inf propagate through it.  Only a sum that is not finite (a NaN or inf, or finite values whose sum
    overflows) falls back to the exact per-entry test.  Checked rows, QIGMN's acting and its stored
    transitions call it on every step, where ``np.isfinite(a).all()`` costs several microseconds.
    """
    total = 0.0
    for a in arrays:
        total += _finite_sum(a) if isinstance(a, np.ndarray) and a.dtype.kind == "f" else float(_SUM(a, None))
    return math.isfinite(total) or all(bool(np.isfinite(a).all()) for a in arrays)


@numba.njit(cache=True)
def _finite_sum(a: np.ndarray) -> float:
    """The sum of a float array's entries in float64, compiled: a numpy reduction's call costs more than
    the few entries of an observation. Only its finiteness is used (the order of the sum is moot)."""
    total = 0.0
    for value in a.flat:
        total += value
    return total


@lru_cache(maxsize=256)
def _prefix_length(keep_key: bytes) -> int:
    """``n`` when the boolean mask whose ``tobytes()`` is ``keep_key`` is the proper prefix ``[:n]``, else 0.

    Cached per mask: learn asks this twice per row, for one of a handful of masks.
    """
    keep = np.frombuffer(keep_key, dtype=bool)
    n = int(np.argmin(keep)) if not keep.all() else len(keep)
    return n if 0 < n < len(keep) and not keep[n:].any() else 0


def _matvec(mats: np.ndarray, vecs: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product.

    Parameters
    ----------
    mats : ndarray of shape (K, M, N)
    vecs : ndarray of shape (K, N)

    Returns
    -------
    out : ndarray of shape (K, M), ``out[k] = mats[k] @ vecs[k]``.
    """
    return np.matmul(mats, vecs[:, :, None])[:, :, 0]


def _inv_and_log_det(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and log-determinant of a batch of small SPD matrices.

    Closed forms for 1x1 and 2x2 blocks (the Q block of a 2-action task, a
    single missing entry): ``np.linalg`` costs more in call overhead than in
    arithmetic at these sizes.

    Parameters
    ----------
    mats : ndarray of shape (K, m, m)

    Returns
    -------
    inv : ndarray of shape (K, m, m)
    log_det : ndarray of shape (K,)
    """
    m = mats.shape[1]
    if m == 1:
        return 1.0 / mats, np.log(mats[:, 0, 0])
    if m == 2:
        a, b, d = mats[:, 0, 0], mats[:, 0, 1], mats[:, 1, 1]
        det = a * d - b * b
        # Filled in place: np.stack costs several times the arithmetic at this size.
        inv = np.empty_like(mats)
        inv[:, 0, 0], inv[:, 0, 1], inv[:, 1, 0], inv[:, 1, 1] = d, -b, -b, a
        inv /= det[:, None, None]
        return inv, np.log(det)
    return np.linalg.inv(mats), np.linalg.slogdet(mats)[1]


def _mahalanobis(diff: np.ndarray, precisions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Squared Mahalanobis distance over all dims (eq. 1), and ``Lam e``.

    Parameters
    ----------
    diff : ndarray of shape (K, D)
    precisions : ndarray of shape (K, D, D)

    Returns
    -------
    d2 : ndarray of shape (K,)
    lam_e : ndarray of shape (K, D)
        ``Lam_j (x - mu_j)``, reused by the rank-one update.
    """
    lam_e = _matvec(precisions, diff)
    return _SUM(diff * lam_e, 1), lam_e


def _marginal_mahalanobis(
    diff: np.ndarray,
    precisions: np.ndarray,
    log_det: np.ndarray,
    keep: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Squared Mahalanobis distance (eq. 1) and log|C| of the marginal over ``keep``.

    The marginal of dims ``o`` has precision ``Lam_oo - Lam_om Lam_mm^-1 Lam_mo``
    (Schur complement) and ``log|C_oo| = log|C| + log|Lam_mm|``; only the
    small dropped block ``Lam_mm`` is ever factorised.  The same block gives
    the conditional expectation of the dropped deviations,
    ``e_m = -Lam_mm^-1 Lam_mo e_o``.

    Parameters
    ----------
    diff : ndarray of shape (K, D)
        ``x - mu_j``; entries outside ``keep`` are ignored.
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
        ``log|C_j|`` of the full covariance.
    keep : ndarray of bool, shape (D,)
        Dims of the marginal (at least one, not all).

    Returns
    -------
    d2 : ndarray of shape (K,)
    log_det_marginal : ndarray of shape (K,)
    imputed : ndarray of shape (K, D)
        ``e~``: ``diff`` on ``keep``, the conditional expectation ``e_m`` elsewhere.
    lam_imputed : ndarray of shape (K, D)
        ``Lam e~``, equal to ``[Sigma_oo^-1 e_o, 0]``.
    cond_cov : ndarray of shape (K, m, m)
        ``Cov(x_m | x_o) = Lam_mm^-1`` of the dropped block.
    """
    drop = ~keep
    e = np.where(keep, diff, 0.0)
    lam_e = _matvec(precisions, e)  # = Lam[:, :, keep] @ e_keep
    lam_dd_inv, lam_dd_log_det = _inv_and_log_det(precisions[:, drop][:, :, drop])
    y = lam_e[:, drop]  # Lam_mo e_o
    z = _matvec(lam_dd_inv, y)  # -e_m
    d2 = _SUM(e * lam_e, 1) - _SUM(y * z, 1)
    log_det_marginal = log_det + lam_dd_log_det
    imputed = e.copy()
    imputed[:, drop] = -z
    lam_imputed = lam_e - _matvec(precisions[:, :, drop], z)
    lam_imputed[:, drop] = 0.0  # exactly zero in exact arithmetic
    # Rounding in the Schur complement can give -1e-16 for a point at the mean.
    return np.maximum(d2, 0.0), log_det_marginal, imputed, lam_imputed, lam_dd_inv


def _log_posteriors(d2: np.ndarray, log_det: np.ndarray, n_dims: int, sp: np.ndarray) -> np.ndarray:
    """Log posteriors ``log p(j|x)`` (eqs. 2, 3, 13), normalised in log space.

    Parameters
    ----------
    d2, log_det, sp : ndarray of shape (..., K)
    n_dims : int
        Dimension of the (marginal) Gaussian.

    Returns
    -------
    log_post : ndarray of shape (..., K)
    """
    # The prior sp_j / sum(sp) only shifts by a constant that cancels.
    log_joint = -0.5 * (d2 + log_det + n_dims * _LOG_2PI) + np.log(sp)
    log_joint = log_joint - _MAX(log_joint, -1, keepdims=True)
    return log_joint - np.log(_SUM(np.exp(log_joint), -1, keepdims=True))


def _update_precisions_uniform(
    precisions: np.ndarray,
    log_det: np.ndarray,
    lam_e: np.ndarray,
    d2: np.ndarray,
    w: np.ndarray,
    min_shrink: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`_update_precisions` when every dim of a component has the same rate ``w``.

    Then ``a`` and ``b`` are both parallel to ``e`` and the two Sherman-Morrison
    steps collapse to ``Lam_new = Lam_s + coef * u u^T`` with
    ``Lam_s = Lam / (1 - w)``, ``u = Lam_s e``: one outer product of the
    ``Lam e`` already computed for eq. (1).  Same result, same PD rule.

    Parameters
    ----------
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
    lam_e : ndarray of shape (K, D)
        ``Lam e`` before the update.
    d2 : ndarray of shape (K,)
        ``e^T Lam e``.
    w : ndarray of shape (K,)
    min_shrink : float

    Returns
    -------
    precisions, log_det : as :func:`_update_precisions`.
    clipped : ndarray of bool, shape (K,), or None when no component was clipped.
    """
    prec, new_log_det, clipped, any_clipped = _uniform_update_kernel(
        precisions, log_det, lam_e, d2, np.asarray(w, dtype=np.float64), float(min_shrink)
    )
    return prec, new_log_det, (clipped if any_clipped else None)


@numba.njit(cache=True)
def _uniform_update_kernel(
    precisions: np.ndarray, log_det: np.ndarray, lam_e: np.ndarray, d2: np.ndarray, w: np.ndarray, min_shrink: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The arithmetic of :func:`_update_precisions_uniform`, compiled (numba, no fastmath: IEEE, in the
    operation order the numpy version had, so the results are the same bit for bit).

    Returns the new precisions (K, D, D), log-determinants (K,), the PD rule's clipped mask (K,) and
    whether it clipped any component.
    """
    n, dim = precisions.shape[0], precisions.shape[1]
    prec = np.empty((n, dim, dim))
    new_log_det = np.empty(n)
    clipped = np.zeros(n, dtype=np.bool_)
    any_clipped = False
    r_max = 1.0 - min_shrink
    for k in range(n):
        keep = 1.0 - w[k]
        d2s = d2[k] / keep  # e^T Lam_s e
        kappa2 = w[k] * keep * keep  # |a|^2 / |e|^2 = w (1 - w)^2
        q = kappa2 * d2s
        # Lam_a e = u / (1 + q), so r = b^T Lam_a b = w^2 d2s / (1 + q).
        one_q = 1.0 + q
        w2 = w[k] * w[k]
        r = w2 * d2s / one_q
        if r > r_max:  # the PD rule: scale |b|^2 so that 1 - r = min_shrink
            clipped[k] = True
            any_clipped = True
            w2 = w2 * (r_max / r)
            r = r_max
        coef = -kappa2 / one_q + w2 / (one_q**2 * (1.0 - r))
        log_factor = np.log1p(q) + np.log1p(-r)
        # Lam_new = Lam / keep + coef u u^T with u = Lam e / keep: the outer product first, then the
        # scalar, which keeps the matrix exactly symmetric.
        for i in range(dim):
            u_i = lam_e[k, i] / keep
            for j in range(dim):
                prec[k, i, j] = precisions[k, i, j] / keep + coef * (u_i * (lam_e[k, j] / keep))
        new_log_det[k] = log_det[k] + dim * np.log(keep) + log_factor
    return prec, new_log_det, clipped, any_clipped


def _update_precisions(
    precisions: np.ndarray,
    log_det: np.ndarray,
    diff: np.ndarray,
    rate: np.ndarray,
    decay: np.ndarray,
    min_shrink: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact precision / log-determinant update of ``C_new = S C S + a a^T - b b^T``.

    With ``a = sqrt(w) (1 - w) e`` (eq. 10) and ``b = w e`` (eq. 8), ``w`` the covariance rate.

    Worked in the unscaled frame: with ``M = Lam``, ``a~ = S^-1 a``, ``b~ = S^-1 b``,
    ``u = M a~``, ``v = M b~`` (one batched matmul for both)::

        Lam_new = S^-1 (M - u u^T / (1 + q) + z z^T / (1 - r)) S^-1
        q = a~.u,   z = v - u (u.b~) / (1 + q),   r = b~.v - (u.b~)^2 / (1 + q)

    which is the Sherman-Morrison update by ``a`` followed by the downdate by
    ``b`` of ``(S C S)^-1 = S^-1 Lam S^-1``; the log-determinant follows from
    the determinant lemma (eq. 12).

    Parameters
    ----------
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
    diff : ndarray of shape (K, D)
        ``e = x - mu_old`` (eq. 6), zero at missing entries.
    rate : ndarray of shape (K, D)
        Covariance rate ``w`` (eqs. 7/8), per dimension.
    decay : ndarray of shape (K, D)
        Rate by which the covariance is scaled, ``S = diag(sqrt(1 - decay))``;
        equal to ``rate`` except at missing entries (0 there under "keep").
    min_shrink : float
        Lower bound of the downdate factor (positive-definiteness rule).

    Returns
    -------
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
    clipped : ndarray of bool, shape (K,)
        Components whose downdate was shortened by the PD rule.
    """
    keep = 1.0 - decay
    s = np.sqrt(keep)
    log_det = log_det + _SUM(np.log(keep), 1)  # log|S C S| = log|C| + sum log(1 - decay)
    a_t = np.sqrt(rate) * (1.0 - rate) * diff / s  # S^-1 sqrt(w) e*  (eq. 10)
    b_t = rate * diff / s  # S^-1 dmu  (eq. 8)
    ab = np.empty((*a_t.shape, 2))  # [a~, b~] as columns, filled in place (np.stack costs more here)
    ab[:, :, 0], ab[:, :, 1] = a_t, b_t
    uv = np.matmul(precisions, ab)  # (K, D, 2)
    u, v = uv[:, :, 0], uv[:, :, 1]
    q = _SUM(a_t * u, 1)
    ub = _SUM(b_t * u, 1)
    z = v - u * (ub / (1.0 + q))[:, None]
    r = _SUM(b_t * v, 1) - ub * ub / (1.0 + q)
    r_max = 1.0 - min_shrink
    clipped = r > r_max
    if _ANY(clipped):
        # PD rule: shorten b so the downdate factor 1 - r equals min_shrink.
        z = z * np.sqrt(r_max / np.where(clipped, r, r_max)).clip(max=1.0)[:, None]
        r = np.minimum(r, r_max)
    core = (
        precisions
        - (u[:, :, None] * u[:, None, :]) / (1.0 + q)[:, None, None]
        + (z[:, :, None] * z[:, None, :]) / (1.0 - r)[:, None, None]
    )
    return core / (s[:, :, None] * s[:, None, :]), log_det + np.log1p(q) + np.log1p(-r), clipped


def _add_conditional_block(
    precisions: np.ndarray,
    log_det: np.ndarray,
    drop: np.ndarray,
    lam_dd: np.ndarray,
    coef: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Add ``G = D Sigma D`` on the dropped block of each covariance, in precision form (Woodbury).

    This is the E-step term of online EM with missing data: the expected outer
    product of the deviation is ``e~ e~^T + [0, 0; 0, Cov(x_m | x_o)]``, and
    ``Cov(x_m | x_o) = Sigma = Lam_mm^-1`` of the precision *before* the update.
    With ``D = diag(sqrt(coef))`` and the m x m inner ``N = Lam_mm + D P_mm D``::

        P_new = P - (P[:, m] D) N^-1 (D P[m, :]),    log|C_new| = log|C| + log|N| - log|Lam_mm|

    (the Woodbury identity with ``G^-1 + P_mm = D^-1 N D^-1``; valid for ``coef = 0``).

    Parameters
    ----------
    precisions : ndarray of shape (K, D, D)
        The precision ``P`` to add to (possibly already rescaled).
    log_det : ndarray of shape (K,)
    drop : ndarray of bool, shape (D,)
        The m missing dims.
    lam_dd : ndarray of shape (K, m, m)
        ``Lam_mm`` of the precision before the update (so ``Sigma = lam_dd^-1``).
    coef : ndarray of shape (K, m)
        Per-dim weights of the block, ``w (1 - w)``.

    Returns
    -------
    precisions, log_det
    """
    d = np.sqrt(coef)
    dd = d[:, :, None] * d[:, None, :]
    inner_inv, inner_log_det = _inv_and_log_det(lam_dd + precisions[:, drop][:, :, drop] * dd)
    p_m_d = precisions[:, :, drop] * d[:, None, :]  # P[:, m] D, shape (K, D, m)
    correction = np.matmul(np.matmul(p_m_d, inner_inv), p_m_d.transpose(0, 2, 1))
    correction = 0.5 * (correction + correction.transpose(0, 2, 1))  # exact symmetry
    return precisions - correction, log_det + inner_log_det - _inv_and_log_det(lam_dd)[1]


def _apply_variance_floor(
    precisions: np.ndarray, log_det: np.ndarray, max_precision: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rescale components whose conditional precision exceeds ``max_precision``.

    Called only when :func:`_guard_summary` found a diagonal entry above its bound.

    Parameters
    ----------
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
    max_precision : ndarray of shape (D,)

    Returns
    -------
    precisions, log_det : rescaled copies.
    """
    diag = precisions.diagonal(0, 1, 2)
    # Diagonal congruence D Lam D with d_i = sqrt(max / Lam_ii) where exceeded:
    # PD-preserving and exact; log|C| grows by -2 sum log d_i.
    d = np.sqrt(np.minimum(max_precision / diag, 1.0))
    scaled = precisions * (d[:, :, None] * d[:, None, :])
    return scaled, log_det - 2.0 * np.log(d).sum(1)


@numba.njit(cache=True)
def _guard_summary(
    precisions: np.ndarray, log_det: np.ndarray, delta_mu: np.ndarray, max_precision: np.ndarray
) -> tuple[bool, float]:
    """What the update's first guards need, in one pass over the new parameters (compiled: at K=1, D=6
    the numpy reductions it replaces cost more than the update).

    Parameters
    ----------
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
    delta_mu : ndarray of shape (K, D)
    max_precision : ndarray of shape (D,), the variance floor's bound on each diagonal entry

    Returns
    -------
    exceeds : whether a diagonal entry is above ``max_precision`` (the variance floor applies)
    total : the sum of every entry of the three arrays; finite proves them all finite (NaN and inf
        propagate), else the caller tests entry by entry
    """
    n, dim = precisions.shape[0], precisions.shape[1]
    exceeds = False
    total = 0.0
    for k in range(n):
        for i in range(dim):
            if precisions[k, i, i] > max_precision[i]:
                exceeds = True
            for j in range(dim):
                total += precisions[k, i, j]
            total += delta_mu[k, i]
        total += log_det[k]
    return exceeds, total


@numba.njit(cache=True)
def _pd_bounds(precisions: np.ndarray, log_det: np.ndarray) -> np.ndarray:
    """``log(det R / D^(D-1))`` of :func:`_uncertified` for each (K, D, D) precision, shape (K,).

    NaN when a diagonal entry is not positive (or not a number): such a matrix is never certified.
    """
    n, dim = precisions.shape[0], precisions.shape[1]
    offset = (dim - 1) * math.log(dim)
    bounds = np.empty(n)
    for k in range(n):
        sum_log_diag = 0.0
        for i in range(dim):
            d = precisions[k, i, i]
            sum_log_diag += math.log(d) if d > 0.0 else math.nan
        bounds[k] = -log_det[k] - sum_log_diag - offset
    return bounds


def _uncertified(precisions: np.ndarray, log_det: np.ndarray) -> np.ndarray:
    """Components whose positive definiteness the tracked ``log|C|`` does not certify.

    With ``R = D^-1/2 Lam D^-1/2`` (unit diagonal, so its eigenvalues sum to D),
    ``det R = exp(-log|C|) / prod(diag)`` and ``lambda_min(R) >= det R / D^(D-1)``.

    Parameters
    ----------
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,), their tracked ``log|C|``.

    Returns
    -------
    mask : ndarray of bool, shape (K,); True where a Cholesky check is needed
        (bound below 1e-10, a non-positive diagonal entry, or a non-finite value).
    """
    return ~(_pd_bounds(precisions, log_det) >= _LOG_PD_CERTIFICATE)


def _repair_indefinite(precisions: np.ndarray, log_det: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rounding guard: restore positive definiteness of components that lost it.

    The update rules keep every precision positive definite in exact
    arithmetic; only rounding at condition numbers near 1e14 (diverging data)
    can break that.  A component with an eigenvalue at or below 1e-12 of its
    largest (including a negative one) gets its eigenvalues clipped to that
    floor, and its log-determinant is recomputed from them.

    Parameters
    ----------
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)

    Returns
    -------
    precisions, log_det, repaired : repaired is a bool mask of shape (K,)
    """
    # No Cholesky shortcut: at condition numbers near 1/eps a factorisation can succeed on a matrix
    # whose smallest eigenvalue has already gone negative, which later breaks the inversion of the
    # Q block in recall (seen on MountainCar). The eigenvalues decide.
    eigval, eigvec = np.linalg.eigh(precisions)
    floor = np.maximum(eigval[:, -1:], 1e-300) * 1e-12
    bad = (eigval <= floor).any(axis=1)
    if not bad.any():
        return precisions, log_det, bad
    clipped = np.maximum(eigval, floor)
    rebuilt = np.matmul(eigvec * clipped[:, None, :], np.swapaxes(eigvec, 1, 2))
    rebuilt = 0.5 * (rebuilt + np.swapaxes(rebuilt, 1, 2))
    precisions = np.where(bad[:, None, None], rebuilt, precisions)
    log_det = np.where(bad, -np.log(clipped).sum(axis=1), log_det)
    return precisions, log_det, bad


def _conditional_terms(
    means: np.ndarray,
    precisions: np.ndarray,
    log_det: np.ndarray,
    n_in: int,
    marginal: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
    """Per-component terms of the Gaussian conditional ``p(x[n_in:] | x[:n_in])``, from ``Lam`` alone.

    Parameters
    ----------
    means : ndarray of shape (K, D)
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
    n_in : int
        The inputs are the first ``n_in`` = I dims, the targets the other T.
    marginal : bool, default=True
        Compute ``prec_i``. Only posteriors and distances read it: one component's conditional mean
        does not, and at I = 500 (Taxi's one-hot states) it was a fifth of a Q-learning step.

    Returns
    -------
    mu_i : ndarray of shape (K, I)
    mu_t : ndarray of shape (K, T)
    prec_i : ndarray of shape (K, I, I), or None when not ``marginal``
        Input-marginal precision ``Lam_ii - Lam_it Lam_tt^-1 Lam_ti``.
    log_det_i : ndarray of shape (K,)
        ``log|Sigma_ii| = log|C| + log|Lam_tt|``.
    regression : ndarray of shape (K, T, I)
        ``Lam_tt^-1 Lam_ti``; the conditional mean is ``mu_t - regression (x_i - mu_i)``.
    cond_cov : ndarray of shape (K, T, T)
        ``Cov(x_t | x_i) = Lam_tt^-1``.
    """
    lam_ti = precisions[:, n_in:, :n_in]
    cond_cov, lam_tt_log_det = _inv_and_log_det(precisions[:, n_in:, n_in:])
    regression = np.matmul(cond_cov, lam_ti)
    prec_i = precisions[:, :n_in, :n_in] - np.matmul(np.swapaxes(lam_ti, 1, 2), regression) if marginal else None
    return means[:, :n_in], means[:, n_in:], prec_i, log_det + lam_tt_log_det, regression, cond_cov


def _conditional(
    x_in: np.ndarray,
    terms: tuple[np.ndarray, ...],
    sp: np.ndarray,
    return_cov: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Mixture conditional mean (and covariance) of the targets given the inputs.

    Parameters
    ----------
    x_in : ndarray of shape (n, I)
    terms : output of :func:`_conditional_terms`
    sp : ndarray of shape (K,)
    return_cov : bool

    Returns
    -------
    mean : ndarray of shape (n, T)
        ``sum_j p(j|x_i) x_t,j`` with posteriors from the input marginal.
    cov : ndarray of shape (n, T, T) or None
        Law of total covariance over components.
    """
    mu_i, mu_t, prec_i, log_det_i, regression, cond_cov = terms
    if len(sp) == 1 and not return_cov:
        # One component: its posterior is 1 whatever the distance, so the mean is its own conditional mean.
        # Acting recalls one state per step: np.dot's 2-D product is the stacked matmul's BLAS call (the
        # same bits, checked in the tests) without its (K, n, .) broadcasts, and half a recall's time.
        return mu_t - np.dot(x_in - mu_i, regression[0].T), None
    if len(sp) > 1:
        # Several components: one compiled pass over (row, component) pairs. Numpy's route builds five
        # (K, n, .) temporaries and ran at about 90 ns a pair on the planner's grid (docs/speed).
        mean, second = _mixture_conditional_kernel(
            x_in, mu_i, mu_t, prec_i, log_det_i, regression, cond_cov, np.log(sp), return_cov
        )
        if not return_cov:
            return mean, None
    else:
        diff = x_in[None, :, :] - mu_i[:, None, :]  # (K, n, I)
        x_t = mu_t[:, None, :] - np.matmul(diff, regression.transpose(0, 2, 1))  # (K, n, T)
        mean = x_t[0]  # one component: its posterior is 1 whatever the distance
        second = cond_cov[0][None] + x_t[0][:, :, None] * x_t[0][:, None, :]
    cov = second - mean[:, :, None] * mean[:, None, :]
    return mean, 0.5 * (cov + np.swapaxes(cov, 1, 2))


@numba.njit(cache=True)
def _mixture_conditional_kernel(
    x_in: np.ndarray,
    mu_i: np.ndarray,
    mu_t: np.ndarray,
    prec_i: np.ndarray,
    log_det_i: np.ndarray,
    regression: np.ndarray,
    cond_cov: np.ndarray,
    log_sp: np.ndarray,
    with_second: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Posterior-weighted conditional means (and second moments) of a mixture, row by row, compiled.

    Per row ``x`` and component ``j``: ``e = x - mu_i,j``, the component's conditional mean
    ``x_t,j = mu_t,j - R_j e`` (the Gaussian conditional, ``R_j = Lam_tt^-1 Lam_ti``), the input-marginal
    distance ``d2_j = e^T Lam_ii.t e`` and the posterior ``p(j|x)`` of eqs. (2), (3) and (13) normalised in
    log space (the ``(2 pi)^-I/2`` factor is common to all components and cancels). Then the mixture's
    ``sum_j p(j|x) x_t,j`` and, when ``with_second``, ``sum_j p(j|x) (Cov_j + x_t,j x_t,j^T)`` (the law of
    total covariance's first term). No fastmath: IEEE arithmetic, no reordering.

    Parameters
    ----------
    x_in : ndarray of shape (n, I)
    mu_i, mu_t, prec_i, log_det_i, regression, cond_cov : the terms of :func:`_conditional_terms`,
        shapes (K, I), (K, T), (K, I, I), (K,), (K, T, I), (K, T, T)
    log_sp : ndarray of shape (K,)
    with_second : bool

    Returns
    -------
    mean : ndarray of shape (n, T)
    second : ndarray of shape (n, T, T), or of shape (0, T, T) without ``with_second``
    """
    n, n_in = x_in.shape
    k_count, n_t = mu_t.shape
    mean = np.zeros((n, n_t))
    second = np.zeros((n if with_second else 0, n_t, n_t))
    e = np.empty(n_in)
    x_t = np.empty((k_count, n_t))
    log_joint = np.empty(k_count)
    sums = np.empty(n_t)
    for r in range(n):
        top = -np.inf
        for k in range(k_count):
            for i in range(n_in):
                e[i] = x_in[r, i] - mu_i[k, i]
            d2 = 0.0
            for i in range(n_in):
                acc = 0.0
                for j in range(n_in):
                    acc += prec_i[k, i, j] * e[j]
                d2 += e[i] * acc
            for t in range(n_t):
                acc = 0.0
                for i in range(n_in):
                    acc += regression[k, t, i] * e[i]
                x_t[k, t] = mu_t[k, t] - acc
            # Rounding can give d2 = -1e-16 at the mean; a distance is never negative.
            log_joint[k] = -0.5 * (max(d2, 0.0) + log_det_i[k]) + log_sp[k]
            top = max(top, log_joint[k])
        # Sums weighted by the unnormalised posteriors exp(log_joint - top), divided once by their total.
        total = 0.0
        sums[:] = 0.0
        for k in range(k_count):
            weight = math.exp(log_joint[k] - top)
            log_joint[k] = weight
            total += weight
            for t in range(n_t):
                sums[t] += weight * x_t[k, t]
        for t in range(n_t):
            mean[r, t] = sums[t] / total
        if with_second:
            for k in range(k_count):
                for t in range(n_t):
                    for u in range(n_t):
                        second[r, t, u] += log_joint[k] * (cond_cov[k, t, u] + x_t[k, t] * x_t[k, u])
            for t in range(n_t):
                for u in range(n_t):
                    second[r, t, u] /= total
    return mean, second


@numba.njit(cache=True)
def _cho_solve_vectors(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``y_k = (L_k L_k^T)^-1 b_k`` by forward then back substitution, 2 T^2 flops per component, compiled:
    numpy has no batched triangular solve, and ``np.linalg.solve`` would factorise ``Lam_tt`` a second time.

    Parameters
    ----------
    chol : ndarray of shape (K, T, T), lower-triangular Cholesky factors ``L_k``
    rhs : ndarray of shape (K, T)

    Returns
    -------
    y : ndarray of shape (K, T)
    """
    n, dim = rhs.shape
    out = np.empty((n, dim))
    z = np.empty(dim)
    for k in range(n):
        for i in range(dim):  # L z = b
            acc = rhs[k, i]
            for j in range(i):
                acc -= chol[k, i, j] * z[j]
            z[i] = acc / chol[k, i, i]
        for i in range(dim - 1, -1, -1):  # L^T y = z
            acc = z[i]
            for j in range(i + 1, dim):
                acc -= chol[k, j, i] * out[k, j]
            out[k, i] = acc / chol[k, i, i]
    return out


def _row_conditional(
    x_in: np.ndarray, means: np.ndarray, precisions: np.ndarray, log_det: np.ndarray, sp: np.ndarray
) -> np.ndarray | None:
    """Mixture conditional mean of the targets given one row of inputs, without the per-component terms.

    The same Gaussian conditional as :func:`_conditional_terms` + :func:`_conditional`, for one row: per
    component, ``y = Lam_tt^-1 Lam_ti e`` (one solve against the row, instead of ``Lam_tt^-1`` and the
    (T, I) regression), the component's mean ``mu_t - y``, its input-marginal distance
    ``e^T Lam_ii e - (Lam_ti e)^T y`` (the Schur complement applied to ``e`` only) and
    ``log|Sigma_ii| = log|C| + log|Lam_tt|`` from the Cholesky factor of ``Lam_tt``. About K T^3 / 3 flops
    against K (3 T^3 + 2 T^2 I) for the terms: the cheaper route for a recall the cache will not serve.

    Parameters
    ----------
    x_in : ndarray of shape (I,)
    means : ndarray of shape (K, D)
    precisions : ndarray of shape (K, D, D)
    log_det : ndarray of shape (K,)
    sp : ndarray of shape (K,)

    Returns
    -------
    mean : ndarray of shape (T,), or None when a ``Lam_tt`` block is not numerically positive
        definite (the caller then takes the terms' route, whose ``inv``/``slogdet`` do not fail).
    """
    n_in = len(x_in)
    try:
        chol = np.linalg.cholesky(precisions[:, n_in:, n_in:])  # Lam_tt = L L^T
    except np.linalg.LinAlgError:
        return None
    diff = x_in - means[:, :n_in]  # (K, I)
    lam_ti_e = _matvec(precisions[:, n_in:, :n_in], diff)  # (K, T)
    y = _cho_solve_vectors(np.ascontiguousarray(chol), lam_ti_e)  # Lam_tt^-1 Lam_ti e
    d2 = np.maximum(_SUM(diff * _matvec(precisions[:, :n_in, :n_in], diff), 1) - _SUM(lam_ti_e * y, 1), 0.0)
    log_det_i = log_det + 2.0 * _SUM(np.log(np.diagonal(chol, axis1=1, axis2=2)), 1)
    post = np.exp(_log_posteriors(d2, log_det_i, n_in, sp))  # (K,)
    return post @ (means[:, n_in:] - y)


def _marginal_from_terms(
    x: np.ndarray, missing: np.ndarray, terms: tuple[np.ndarray, ...], n_in: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marginal over the observed entries of ``x`` from conditional terms of a prefix split.

    When every missing entry lies after the first ``n_in`` dims, the observed
    marginal factorises as ``p(x_in) p(x_t,obs | x_in)``: its Mahalanobis
    distance is ``d2_in + d2_{t|in}`` and ``log|C_oo| = log|C_in| + log|Cov(x_t,obs | x_in)|``.
    This reuses the terms a preceding ``recall`` already computed (Q-learning
    recalls Q(s') and then learns [s, target, NaN..] on the same model).

    Parameters
    ----------
    x : ndarray of shape (D,)
    missing : ndarray of bool, shape (D,), all False in ``[:n_in]``
    terms : output of :func:`_conditional_terms` for inputs ``[:n_in]``
    n_in : int

    Returns
    -------
    d2 : ndarray of shape (K,)
        Over all observed entries.
    log_det : ndarray of shape (K,)
        ``log|C_oo|`` of the observed marginal.
    d2_in : ndarray of shape (K,)
        Over the first ``n_in`` entries only.
    """
    mu_i, mu_t, prec_i, log_det_i, regression, cond_cov = terms
    diff_i = x[:n_in] - mu_i  # (K, I)
    d2_in = np.maximum(_SUM(_matvec(prec_i, diff_i) * diff_i, 1), 0.0)
    seen = ~missing[n_in:]  # observed targets
    n_seen = int(seen.sum())
    if n_seen == 0:
        return d2_in, log_det_i, d2_in
    resid = (x[n_in:] - (mu_t - _matvec(regression, diff_i)))[:, seen]  # (K, n_seen)
    if n_seen == 1:  # the Q-learning case: one target entry
        var = cond_cov[:, int(np.argmax(seen)), int(np.argmax(seen))]
        return d2_in + resid[:, 0] * resid[:, 0] / var, log_det_i + np.log(var), d2_in
    sub_inv, sub_log_det = _inv_and_log_det(cond_cov[:, seen][:, :, seen])
    d2 = d2_in + np.maximum(_SUM(_matvec(sub_inv, resid) * resid, 1), 0.0)
    return d2, log_det_i + sub_log_det, d2_in


def _as_index_mask(dims: Sequence[int] | np.ndarray | None, dim: int, name: str) -> np.ndarray | None:
    """Boolean mask of shape (dim,) from a list of dimension indices, or None."""
    if dims is None:
        return None
    idx = np.asarray(dims)
    if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
        raise ValueError(f"{name} must be a 1-D sequence of integer indices, got {dims!r}")
    if idx.size and (idx.min() < -dim or idx.max() >= dim):
        raise ValueError(f"{name} has indices outside [0, {dim}): {idx.tolist()}")
    mask = np.zeros(dim, dtype=bool)
    mask[idx] = True
    if mask.sum() != idx.size:
        raise ValueError(f"{name} has repeated indices: {idx.tolist()}")
    return mask


# --------------------------------------------------------------------------
# The estimator
# --------------------------------------------------------------------------
# What get_state / from_state carry: the constructor's arguments, the fitted arrays, the counters.
_CONSTRUCTOR_ARGS = (
    "dim", "sigma_ini", "beta", "novelty_dims", "posterior_dims", "alpha_dims", "alpha", "min_shrink",
    "variance_floor", "missing_covariance", "mean_ini", "max_components", "v_min", "sp_min",
)  # fmt: skip
_FITTED = ("means_", "precisions_", "log_det_covariances_", "sp_", "v_")
_COUNTERS = ("n_created_", "n_pruned_", "n_updates_", "n_pd_clipped_", "n_rejected_", "n_repaired_")


class IGMN:
    """Incremental Gaussian Mixture Network (fast precision-matrix variant).

    Parameters
    ----------
    dim : int
        Dimension ``D`` of the joint vectors (inputs and outputs concatenated).
    sigma_ini : float or array-like of shape (dim,)
        Standard deviations of a new component (``sigma_ini`` of Algorithm 1;
        its covariance is ``diag(sigma_ini**2)``).
    beta : float, default=0.1
        Novelty level in (0, 1]: a point creates a component when its squared
        Mahalanobis distance to every component is at least
        ``chi2.ppf(1 - beta, df)``, ``df`` the number of observed novelty dims.
    novelty_dims : sequence of int, optional
        Dims that enter the novelty test (their marginal).  Default: all.
    posterior_dims : sequence of int, optional
        Dims whose (observed) marginal gives the posteriors of an update.
        Default: all observed dims (the paper).  Passing the input dims makes
        learning gate on the inputs as recall does (a mixture of experts), so
        a target never chooses which component learns it.
    alpha_dims : sequence of int, optional
        Dims whose means learn at the fixed rate ``w = p(j|x) * alpha`` instead
        of ``p(j|x) / sp_j`` (the paper's separate rate for the Q-values); the
        covariance moves at the smallest of the dims' rates (see "Mixed rates").
    alpha : float, default=0.1
        Rate for ``alpha_dims``, in [0, 1).  May be changed between calls
        (an annealing schedule); 0 freezes those dims.
    min_shrink : float, default=0.1
        PD rule: lower bound in (0, 1) of the IGMN downdate factor, i.e. the
        fraction of variance a single update may leave along its worst direction.
    variance_floor : float, default=1e-8
        Conditional variance of dim ``i`` never falls below
        ``variance_floor * sigma_ini_i**2``.
    missing_covariance : {"keep", "impute"}, default="keep"
        Covariance rule for missing (NaN) entries; see the module docstring.
    mean_ini : float or array-like of shape (dim,), default=0.0
        Value of entries no component informs: missing entries of a new
        component when the model is empty, and ``recall`` of an empty model.
    max_components : int, optional
        Cap on the number of components; at the cap a novel point updates
        the existing components instead of creating one.
    v_min, sp_min : float, optional
        Pruning (Algorithm 1 of the IGMN papers): after an update, components
        with age ``v > v_min`` and ``sp < sp_min`` are removed.  Off unless
        both are given.

    Attributes
    ----------
    means_ : ndarray of shape (K, dim)
    precisions_ : ndarray of shape (K, dim, dim)
    log_det_covariances_ : ndarray of shape (K,)
    sp_ : ndarray of shape (K,)
        Posterior sums (eq. 5).
    v_ : ndarray of shape (K,)
        Ages (eq. 4).
    priors_ : ndarray of shape (K,)
        ``sp_ / sp_.sum()`` (eq. 13).
    n_components_ : int
    n_created_, n_pruned_, n_updates_, n_pd_clipped_, n_rejected_, n_repaired_ : int
        Counters: components created and pruned, update steps, component
        updates whose downdate the PD rule shortened, component updates
        rejected as non-finite (overflowing data), and components repaired by
        the rounding guard.
    """

    def __init__(
        self,
        dim: int,
        sigma_ini: float | Sequence[float] | np.ndarray,
        beta: float = 0.1,
        *,
        novelty_dims: Sequence[int] | np.ndarray | None = None,
        posterior_dims: Sequence[int] | np.ndarray | None = None,
        alpha_dims: Sequence[int] | np.ndarray | None = None,
        alpha: float = 0.1,
        min_shrink: float = 0.1,
        variance_floor: float = 1e-8,
        missing_covariance: MissingCovariance = "keep",
        mean_ini: float | Sequence[float] | np.ndarray = 0.0,
        max_components: int | None = None,
        v_min: float | None = None,
        sp_min: float | None = None,
    ) -> None:
        self.dim = dim
        self.sigma_ini = sigma_ini
        self.beta = beta
        self.novelty_dims = novelty_dims
        self.posterior_dims = posterior_dims
        self.alpha_dims = alpha_dims
        self.alpha = alpha
        self.min_shrink = min_shrink
        self.variance_floor = variance_floor
        self.missing_covariance = missing_covariance
        self.mean_ini = mean_ini
        self.max_components = max_components
        self.v_min = v_min
        self.sp_min = sp_min
        self._check_parameters()
        self.means_ = np.empty((0, dim))
        self.precisions_ = np.empty((0, dim, dim))
        self.log_det_covariances_ = np.empty(0)
        self.sp_ = np.empty(0)
        self.v_ = np.empty(0)
        self.n_created_ = 0
        self.n_pruned_ = 0
        self.n_updates_ = 0
        self.n_pd_clipped_ = 0
        self.n_rejected_ = 0
        self.n_repaired_ = 0
        self._recall_cache: tuple | None = None
        # (n_in, means_, precisions_, log_det_covariances_) of the last recall that took the single-row
        # route: a second recall on the same parameters builds the cache instead (see recall).
        self._row_route_params: tuple | None = None

    # ------------------------------------------------------------------ checks
    def _check_parameters(self) -> None:
        """Validate hyperparameters and derive the cached per-dim arrays."""
        if not isinstance(self.dim, (int, np.integer)) or isinstance(self.dim, bool) or self.dim < 1:
            raise ValueError(f"dim must be a positive integer, got {self.dim!r}")
        dim = int(self.dim)
        sigma = (
            np.broadcast_to(np.asarray(self.sigma_ini, dtype=float), (dim,))
            if np.ndim(self.sigma_ini) == 0
            else np.asarray(self.sigma_ini, dtype=float)
        )
        if sigma.shape != (dim,):
            raise ValueError(f"sigma_ini must be a scalar or have shape ({dim},), got shape {sigma.shape}")
        if not (np.all(np.isfinite(sigma)) and np.all(sigma > 0)):
            raise ValueError(f"sigma_ini must be finite and > 0, got {self.sigma_ini!r}")
        self._check_beta(self.beta)
        self._check_alpha(self.alpha)
        if self.missing_covariance not in ("keep", "impute"):
            raise ValueError(f"missing_covariance must be 'keep' or 'impute', got {self.missing_covariance!r}")
        if not 0.0 < self.min_shrink < 1.0:
            raise ValueError(f"min_shrink must be in (0, 1), got {self.min_shrink!r}")
        if not 0.0 < self.variance_floor < 1.0:
            raise ValueError(f"variance_floor must be in (0, 1), got {self.variance_floor!r}")
        mean_ini = (
            np.broadcast_to(np.asarray(self.mean_ini, dtype=float), (dim,))
            if np.ndim(self.mean_ini) == 0
            else np.asarray(self.mean_ini, dtype=float)
        )
        if mean_ini.shape != (dim,) or not np.all(np.isfinite(mean_ini)):
            raise ValueError(f"mean_ini must be a finite scalar or have shape ({dim},), got {self.mean_ini!r}")
        if self.max_components is not None and (
            not isinstance(self.max_components, (int, np.integer)) or self.max_components < 1
        ):
            raise ValueError(f"max_components must be a positive integer or None, got {self.max_components!r}")
        if (self.v_min is None) != (self.sp_min is None):
            raise ValueError("pruning needs both v_min and sp_min (or neither)")
        self._novelty_mask = _as_index_mask(self.novelty_dims, dim, "novelty_dims")
        if self._novelty_mask is not None and not self._novelty_mask.any():
            raise ValueError("novelty_dims must name at least one dimension")
        self._posterior_mask = _as_index_mask(self.posterior_dims, dim, "posterior_dims")
        if self._posterior_mask is not None and not self._posterior_mask.any():
            raise ValueError("posterior_dims must name at least one dimension")
        alpha_mask = _as_index_mask(self.alpha_dims, dim, "alpha_dims")
        self._alpha_mask = alpha_mask if alpha_mask is not None and alpha_mask.any() else None
        # The same dims as a slice when they are contiguous (QIGMN's Q block): a basic-index write per
        # update instead of a boolean-mask scatter.
        alpha_idx = np.flatnonzero(alpha_mask) if self._alpha_mask is not None else np.empty(0, dtype=int)
        contiguous = alpha_idx.size > 0 and alpha_idx[-1] - alpha_idx[0] + 1 == alpha_idx.size
        self._alpha_index = slice(int(alpha_idx[0]), int(alpha_idx[-1]) + 1) if contiguous else self._alpha_mask
        self._sigma2 = np.array(sigma, dtype=float) ** 2
        self._mean_ini = np.array(mean_ini, dtype=float)
        self._max_precision = 1.0 / (self.variance_floor * self._sigma2)
        self._prec_ini = np.diag(1.0 / self._sigma2)
        self._log_det_ini = float(np.sum(np.log(self._sigma2)))
        self._checked_rates = (self.beta, self.alpha)  # validated just above; learn re-checks on change
        self._guard_period = 1 if dim <= _GUARD_EVERY_UPDATE_UP_TO else dim  # see _GUARD_EVERY_UPDATE_UP_TO
        # Read-only constants of the fully observed row (the hot path of learn).
        self._no_missing = np.zeros(dim, dtype=bool)
        self._no_missing.flags.writeable = False
        all_dims = np.ones(dim, dtype=bool)
        all_dims.flags.writeable = False
        self._all_dims, self._all_dims_key = all_dims, all_dims.tobytes()
        self._full_novelty_keep = all_dims if self._novelty_mask is None else self._novelty_mask
        self._full_posterior_keep = all_dims if self._posterior_mask is None else self._posterior_mask
        self._full_novelty_df = int(self._full_novelty_keep.sum())
        self._full_posterior_n = int(self._full_posterior_keep.sum())
        self._full_novelty_key = self._full_novelty_keep.tobytes()
        self._full_posterior_key = self._full_posterior_keep.tobytes()
        self._masks_cache: dict[bytes, tuple[np.ndarray, int, np.ndarray, int]] = {}  # see _pattern_masks

    @staticmethod
    def _check_beta(beta: float) -> None:
        if not (isinstance(beta, (float, int, np.floating, np.integer)) and 0.0 < beta <= 1.0):
            raise ValueError(f"beta must be in (0, 1], got {beta!r}")

    @staticmethod
    def _check_alpha(alpha: float) -> None:
        if not (isinstance(alpha, (float, int, np.floating, np.integer)) and 0.0 <= alpha < 1.0):
            raise ValueError(f"alpha must be in [0, 1), got {alpha!r}")

    def _check_row(self, x: np.ndarray | Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Validate one training vector.

        Returns
        -------
        row : ndarray of shape (dim,), a float64 copy
        missing : ndarray of bool, shape (dim,)
        """
        row = np.array(x, dtype=float)
        if row.shape != (self.dim,):
            raise ValueError(f"expected a vector of shape ({self.dim},), got shape {row.shape}")
        if all_finite(row):  # the common case: no NaN, no inf
            return row, self._no_missing
        missing = np.isnan(row)
        if np.isinf(row).any():
            raise ValueError(f"input contains inf at dims {np.flatnonzero(np.isinf(row)).tolist()}")
        if missing.all():
            raise ValueError("input has no observed entry (all NaN)")
        return row, missing

    # -------------------------------------------------------------- properties
    @property
    def n_components_(self) -> int:
        return len(self.sp_)

    @property
    def priors_(self) -> np.ndarray:
        return self.sp_ / np.sum(self.sp_) if len(self.sp_) else self.sp_.copy()

    # ---------------------------------------------------------------- learning
    def learn(self, x: np.ndarray | Sequence[float], check_input: bool = True) -> IGMN:
        """Learn one vector (Algorithm 1, one iteration).

        Parameters
        ----------
        x : array-like of shape (dim,)
            May hold NaN for missing entries; no inf, not all NaN.
        check_input : bool, default=True
            Validate ``x`` and the hyperparameters.  Pass False only with a
            float64 array of shape (dim,) already known to be valid (a hot loop
            that validated its data once, as QIGMN does).

        Returns
        -------
        self
        """
        if check_input:
            checked_beta, checked_alpha = self._checked_rates
            # Identity, not equality: any assignment between calls (e.g. an array) is re-validated, with its own error.
            if self.beta is not checked_beta or self.alpha is not checked_alpha:
                self._check_beta(self.beta)
                self._check_alpha(self.alpha)
                self._checked_rates = (self.beta, self.alpha)
            self._learn_row(*self._check_row(x))
        else:
            self._learn_row(x, np.isnan(x))  # type: ignore[arg-type]
        return self

    def partial_fit(self, X: np.ndarray | Sequence[Sequence[float]]) -> IGMN:
        """Learn the rows of ``X`` in order (one pass).

        All rows are validated before the first is learned, so a bad row
        leaves the model unchanged.

        Parameters
        ----------
        X : array-like of shape (n_samples, dim)

        Returns
        -------
        self
        """
        self._check_beta(self.beta)
        self._check_alpha(self.alpha)
        rows = np.array(X, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != self.dim:
            raise ValueError(f"expected an array of shape (n_samples, {self.dim}), got shape {rows.shape}")
        if np.isinf(rows).any():
            raise ValueError(f"input contains inf in rows {np.flatnonzero(np.isinf(rows).any(axis=1)).tolist()}")
        missing = np.isnan(rows)
        all_nan = missing.all(axis=1)
        if all_nan.any():
            raise ValueError(f"rows {np.flatnonzero(all_nan).tolist()} have no observed entry (all NaN)")
        for row, row_missing in zip(rows, missing):
            self._learn_row(row, row_missing)
        return self

    def _learn_row(self, x: np.ndarray, missing: np.ndarray) -> None:
        """Novelty test, then create or update (Algorithm 1 body) for a validated row.

        Parameters
        ----------
        x : ndarray of shape (dim,)
        missing : ndarray of bool, shape (dim,)
        """
        if self.n_components_ == 0:
            self._create(x, missing if missing.any() else None)
            return
        has_missing = missing is not self._no_missing and bool(_ANY(missing))
        observed = ~missing if has_missing else self._all_dims
        if has_missing:
            diff = np.where(observed, x, 0.0) - self.means_
            diff[:, missing] = 0.0  # an unobserved entry has no error of its own
        else:
            diff = x - self.means_  # eq. 6
        # Quantities of the observed marginal that the update itself needs (eq. 1).
        lam_diff = d2_obs = log_det_obs = None
        if not has_missing:
            d2_obs, lam_diff = _mahalanobis(diff, self.precisions_)
            log_det_obs = self.log_det_covariances_
        elif self.missing_covariance == "impute":
            d2_obs, log_det_obs, diff, lam_diff, _ = _marginal_mahalanobis(
                diff, self.precisions_, self.log_det_covariances_, observed
            )
        key = observed.tobytes() if has_missing else self._all_dims_key
        known = {key: (d2_obs, log_det_obs)} if d2_obs is not None else {}

        if has_missing:
            nov_keep, df, post_keep, n_post = self._pattern_masks(key, observed)
        else:
            nov_keep, df = self._full_novelty_keep, self._full_novelty_df
            post_keep, n_post = self._full_posterior_keep, self._full_posterior_n
        nov_key = None if has_missing else self._full_novelty_key
        if self._is_novel(x, diff, missing, nov_keep, known, nov_key, df):
            self._create(x, missing if has_missing else None)
            return
        post_key = None if has_missing else self._full_posterior_key
        post = self._posteriors(x, diff, missing, post_keep, known, post_key, n_post)
        self._update(diff, post, missing if has_missing else None, lam_diff, d2_obs if lam_diff is not None else None)
        self._prune()

    def _pattern_masks(self, key: bytes, observed: np.ndarray) -> tuple[np.ndarray, int, np.ndarray, int]:
        """Novelty and posterior masks of a row with observed dims ``observed`` (``key`` its bytes), cached.

        Returns ``(nov_keep, df, post_keep, n_post)``: the observed novelty dims and their count, the
        observed posterior dims (all observed dims when none is) and their count.  Q-learning rows
        have one missing pattern per action, so the cache stays that small.
        """
        masks = self._masks_cache.get(key)
        if masks is None:
            observed = observed.copy()
            observed.flags.writeable = False
            nov_keep = observed if self._novelty_mask is None else self._novelty_mask & observed
            post_keep = observed if self._posterior_mask is None else self._posterior_mask & observed
            if not post_keep.any():
                post_keep = observed
            masks = (nov_keep, int(nov_keep.sum()), post_keep, int(post_keep.sum()))
            self._masks_cache[key] = masks
        return masks

    def _distance(
        self,
        x: np.ndarray,
        diff: np.ndarray,
        missing: np.ndarray,
        keep: np.ndarray,
        known: dict[bytes, tuple],
        key: bytes | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Squared Mahalanobis distance and log|C| of the marginal over ``keep`` (observed dims).

        Picks the cheapest exact route: an already computed result, the cached
        recall terms when ``keep`` is a prefix or when every missing entry lies
        in the target block of the cached prefix, else the Schur complement.

        Returns
        -------
        d2, log_det : ndarrays of shape (K,)
        """
        if key is None:  # the caller passes the precomputed key of a fully observed row
            key = keep.tobytes()
        if key in known:
            return known[key]
        n = _prefix_length(key)
        if n:  # keep is the prefix [:n]
            mu_i, _, prec_i, log_det_i, _, _ = self._recall_terms(n)
            diff_i = diff[:, :n]  # = x[:n] - mu_i: the prefix dims are observed, so diff holds exactly that
            result = (np.maximum(_SUM(_matvec(prec_i, diff_i) * diff_i, 1), 0.0), log_det_i)
        else:
            n_in = self._prefix_split(missing) if missing.any() else None
            if n_in is not None and np.array_equal(keep, ~missing):
                result = _marginal_from_terms(x, missing, self._recall_terms(n_in), n_in)[:2]
            else:
                result = _marginal_mahalanobis(diff, self.precisions_, self.log_det_covariances_, keep)[:2]
        known[key] = result
        return result

    def _prefix_split(self, missing: np.ndarray) -> int | None:
        """An ``n_in`` with no missing entry in ``[:n_in]``, preferring the one recall last used.

        Returns None when the first entry is missing (no prefix to condition on).
        """
        first_missing = int(np.argmax(missing))
        if first_missing == 0:
            return None
        cached = self._recall_cache
        if cached is not None and cached[0] <= first_missing:
            return int(cached[0])
        return first_missing

    def _is_novel(
        self,
        x: np.ndarray,
        diff: np.ndarray,
        missing: np.ndarray,
        keep: np.ndarray,
        known: dict,
        key: bytes | None,
        df: int,
    ) -> bool:
        """Algorithm 1's test over the dims ``keep`` (``df`` of them): room to create, and no component
        closer than ``chi2_{df, 1-beta}``. The distance is computed only when it can decide: at the
        component cap it cannot (at one component's cap, with Taxi's 500 one-hot states, it read an
        input-marginal precision of 500 x 500)."""
        if df == 0 or (self.max_components is not None and self.n_components_ >= self.max_components):
            return False
        d2 = self._distance(x, diff, missing, keep, known, key)[0]
        return bool(_MIN(d2) >= _novelty_threshold(float(self.beta), df))

    def _posteriors(
        self,
        x: np.ndarray,
        diff: np.ndarray,
        missing: np.ndarray,
        keep: np.ndarray,
        known: dict,
        key: bytes | None,
        n_dims: int,
    ) -> np.ndarray:
        """``p(j|x)`` (eq. 3) of shape (K,) from the marginal over the dims ``keep`` (``n_dims`` of them);
        exactly 1 for a single component, whose distance is then not computed."""
        if self.n_components_ == 1:
            return _ONE
        d2, log_det = self._distance(x, diff, missing, keep, known, key)
        return np.exp(_log_posteriors(d2, log_det, n_dims, self.sp_))

    def _rates(self, post: np.ndarray, sp: np.ndarray) -> np.ndarray:
        """Per-dimension learning rates of shape (K, D): ``p/sp`` (eq. 7), ``p * alpha`` on ``alpha_dims``."""
        rate = np.empty((len(post), self.dim))
        rate[:] = (post / sp)[:, None]
        if self._alpha_mask is not None:
            rate[:, self._alpha_index] = (post * self.alpha)[:, None]  # paper's separate rate for Q
        return rate

    def _update(
        self,
        diff: np.ndarray,
        post: np.ndarray,
        missing: np.ndarray | None,
        lam_diff: np.ndarray | None,
        d2: np.ndarray | None,
    ) -> None:
        """Update the components by their posteriors (Algorithm 2), without any inversion.

        Only components with ``p(j|x) > 1e-16`` are recomputed: for the others
        ``w <= p`` and the change ``w d2`` lies below float64 resolution, while
        ``sp`` and ``v`` still advance for all (eqs. 4, 5).  With many small
        components this turns the O(K D^2) update into O(k_active D^2) plus copies.

        Parameters
        ----------
        diff : ndarray of shape (K, D)
            ``x - mu_j`` (eq. 6); at missing entries zero, or the imputed deviation
            under ``missing_covariance="impute"``.
        post : ndarray of shape (K,)
            Posteriors ``p(j|x)`` (eq. 3).
        missing : ndarray of bool, shape (D,), or None
        lam_diff, d2 : ndarray of shape (K, D) and (K,), or None
            ``Lam diff`` and ``diff^T Lam diff``; known (and then used by the
            single-outer-product update) unless the row has missing entries under "keep".
        """
        sp = self.sp_ + post  # eq. 5
        # One reduction for the common case of every component active (NaN-safe: min() NaN fails the test).
        idx = None if _MIN(post) > _MIN_POSTERIOR else np.flatnonzero(post > _MIN_POSTERIOR)
        if idx is None:
            changes = self._component_update(
                self.precisions_, self.log_det_covariances_, diff, post, sp, missing, lam_diff, d2
            )
        else:
            changes = self._component_update(
                self.precisions_[idx],
                self.log_det_covariances_[idx],
                diff[idx],
                post[idx],
                sp[idx],
                missing,
                None if lam_diff is None else lam_diff[idx],
                None if d2 is None else d2[idx],
            )
        self._commit_update(idx, *changes, sp)

    def _component_update(
        self,
        precisions: np.ndarray,
        log_det: np.ndarray,
        diff: np.ndarray,
        post: np.ndarray,
        sp: np.ndarray,
        missing: np.ndarray | None,
        lam_diff: np.ndarray | None,
        d2: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """New parameters of the k updated components (arrays with leading dim k).

        Each mean moves at its own rate; the covariance at one rate per component, the smallest of
        its dims' rates (see "Mixed rates").  A fully observed row or an "impute" row has ``lam_diff``
        and ``d2`` known and ``S`` a scalar, hence the single outer product of
        :func:`_update_precisions_uniform`; only "keep" with missing entries (rate 0 there) takes
        the general :func:`_update_precisions`.

        Returns
        -------
        delta_mu : ndarray of shape (k, D)
        precisions : ndarray of shape (k, D, D)
        log_det : ndarray of shape (k,)
        clipped : ndarray of bool, shape (k,), or None (nothing clipped)
        """
        if missing is None or self.missing_covariance == "impute":
            assert lam_diff is not None and d2 is not None  # _learn_row computes both for these rows
            if self._alpha_mask is None:
                # One rate p/sp for every dim (eq. 7): keep it a (k, 1) column, no (k, D) array needed.
                w_cov = post / sp
                rate = w_cov[:, None]
            else:
                rate = self._rates(post, sp)
                w_cov = _MIN(rate, 1)
            prec, new_log_det, clipped = _update_precisions_uniform(
                precisions, log_det, lam_diff, d2, w_cov, self.min_shrink
            )
            if missing is not None:
                # E-step term w (1 - w) Cov(x_m | x_o).  Lam e~ is zero on the missing block, so the
                # block and the rank-one term do not interact: add the block correction to the result.
                scaled = precisions / (1.0 - w_cov)[:, None, None]
                coef = np.repeat((w_cov * (1.0 - w_cov))[:, None], int(missing.sum()), axis=1)
                lam_mm = precisions[:, missing][:, :, missing]
                blocked, new_log_det = _add_conditional_block(scaled, new_log_det, missing, lam_mm, coef)
                prec = prec - (scaled - blocked)
            return rate * diff, prec, new_log_det, clipped
        # "keep" with missing entries: rate 0 there, for the mean and for the covariance's scaling.
        rate = self._rates(post, sp)
        mean_rate = rate.copy()
        mean_rate[:, missing] = 0.0  # an unobserved entry never pulls its mean
        w_cov = rate[:, 0] if self._alpha_mask is None else _MIN(rate, 1)
        cov_rate = np.empty((len(w_cov), self.dim))
        cov_rate[:] = w_cov[:, None]
        decay = cov_rate.copy()
        decay[:, missing] = 0.0
        prec, new_log_det, clipped = _update_precisions(precisions, log_det, diff, cov_rate, decay, self.min_shrink)
        return mean_rate * diff, prec, new_log_det, clipped

    def _commit_update(
        self,
        idx: np.ndarray | None,
        delta_mu: np.ndarray,
        prec: np.ndarray,
        log_det: np.ndarray,
        clipped: np.ndarray | None,
        sp: np.ndarray,
    ) -> None:
        """Apply the guards, then store the new parameters (eqs. 4, 9) of components ``idx``.

        ``idx`` None means all components.  Guards: the variance floor; a component
        whose new parameters are not finite (only reachable with overflowing data)
        keeps its old ones (``n_rejected_``); the rounding guard (``n_repaired_``).
        The parameter arrays are replaced, never written into, and the cached
        recall terms are patched for the changed components only.
        """
        exceeds, total = _guard_summary(prec, log_det, delta_mu, self._max_precision)
        if exceeds:
            prec, log_det = _apply_variance_floor(prec, log_det, self._max_precision)
            total = _guard_summary(prec, log_det, delta_mu, self._max_precision)[1]
        # One scalar test for the common all-finite case (an overflowing sum falls through to the exact test).
        all_finite = math.isfinite(total)
        if all_finite:
            finite = None
        else:
            finite = np.isfinite(prec).all(axis=(1, 2)) & np.isfinite(log_det) & np.isfinite(delta_mu).all(axis=1)
            all_finite = bool(finite.all())
        if all_finite and self.n_updates_ % self._guard_period == 0:
            bound = _pd_bounds(prec, log_det)
            # One reduction for the common case; min() is NaN (so the test fails) if any bound is NaN.
            if not _MIN(bound) >= _LOG_PD_CERTIFICATE:
                sub = np.flatnonzero(~(bound >= _LOG_PD_CERTIFICATE))
                fixed, fixed_log_det, repaired = _repair_indefinite(prec[sub], log_det[sub])
                if repaired.any():
                    prec, log_det = prec.copy(), log_det.copy()
                    prec[sub], log_det[sub] = fixed, fixed_log_det
                    self.n_repaired_ += int(repaired.sum())
        if not all_finite:
            assert finite is not None  # the scalar test failed, so the per-component mask exists
            old_prec = self.precisions_ if idx is None else self.precisions_[idx]
            old_log_det = self.log_det_covariances_ if idx is None else self.log_det_covariances_[idx]
            prec = np.where(finite[:, None, None], prec, old_prec)
            log_det = np.where(finite, log_det, old_log_det)
            delta_mu = np.where(finite[:, None], delta_mu, 0.0)
            self.n_rejected_ += int((~finite).sum())
        cache = self._recall_cache
        fresh = idx is not None and self._cache_is_current(cache)
        if idx is None:
            means = self.means_ + delta_mu  # eqs. 8, 9
            precisions, log_dets = prec, log_det
        else:
            means, precisions, log_dets = self.means_.copy(), self.precisions_.copy(), self.log_det_covariances_.copy()
            means[idx] += delta_mu
            precisions[idx] = prec
            log_dets[idx] = log_det
        if fresh:
            assert cache is not None and idx is not None
            n_in = cache[0]
            sub = _conditional_terms(means[idx], prec, log_det, n_in)
            patched = []
            for full, part in zip(cache[4][2:], sub[2:]):  # prec_i, log_det_i, regression, cond_cov
                full = full.copy()
                full[idx] = part
                patched.append(full)
            self._recall_cache = (n_in, means, precisions, log_dets, (means[:, :n_in], means[:, n_in:], *patched))
        self.means_, self.precisions_, self.log_det_covariances_ = means, precisions, log_dets
        self.sp_ = sp
        self.v_ = self.v_ + 1.0  # eq. 4
        self.n_updates_ += 1
        if clipped is not None:
            self.n_pd_clipped_ += int(np.count_nonzero(clipped))

    def _create(self, x: np.ndarray, missing: np.ndarray | None) -> None:
        """Add a component at ``x`` with covariance ``diag(sigma_ini**2)`` (Algorithm 3)."""
        mean = x.copy()
        if missing is not None:
            if self.n_components_ == 0:
                mean[missing] = self._mean_ini[missing]
            else:
                # Permute so the observed entries come first, then condition on that prefix.
                order = np.concatenate([np.flatnonzero(~missing), np.flatnonzero(missing)])
                n_obs = int((~missing).sum())
                terms = _conditional_terms(
                    self.means_[:, order], self.precisions_[:, order][:, :, order], self.log_det_covariances_, n_obs
                )
                mean[missing] = _conditional(x[None, order[:n_obs]], terms, self.sp_, False)[0][0]
        self.means_ = np.concatenate([self.means_, mean[None]])
        self.precisions_ = np.concatenate([self.precisions_, self._prec_ini[None]])
        self.log_det_covariances_ = np.append(self.log_det_covariances_, self._log_det_ini)
        self.sp_ = np.append(self.sp_, 1.0)
        self.v_ = np.append(self.v_, 1.0)
        self.n_created_ += 1

    def _prune(self) -> None:
        """Remove components with ``v > v_min`` and ``sp < sp_min``."""
        if self.v_min is None or self.sp_min is None:
            return
        remove = (self.v_ > self.v_min) & (self.sp_ < self.sp_min)
        if remove.any():
            keep = ~remove
            self.means_ = self.means_[keep]
            self.precisions_ = self.precisions_[keep]
            self.log_det_covariances_ = self.log_det_covariances_[keep]
            self.sp_ = self.sp_[keep]
            self.v_ = self.v_[keep]
            self.n_pruned_ += int(remove.sum())

    # ------------------------------------------------------------------ recall
    def recall(
        self,
        x_in: np.ndarray | Sequence[float],
        n_inputs: int | None = None,
        return_cov: bool = False,
        check_input: bool = True,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Conditional mean of the last ``dim - n_inputs`` entries given the first ``n_inputs``.

        Parameters
        ----------
        x_in : array-like of shape (n_inputs,) or (n_samples, n_inputs)
        n_inputs : int, optional
            Defaults to ``x_in.shape[-1]``.
        return_cov : bool, default=False
            Also return the mixture's conditional covariance.
        check_input : bool, default=True
            Validate ``x_in``; pass False only with a finite float64 array of
            the right shape (and ``n_inputs`` given).

        Returns
        -------
        mean : ndarray of shape (n_targets,) or (n_samples, n_targets)
        cov : ndarray of shape (n_targets, n_targets) or (n_samples, n_targets, n_targets)
            Only when ``return_cov``.
        """
        X = np.asarray(x_in, dtype=float) if check_input else x_in
        single = X.ndim == 1
        X = X.reshape(1, -1) if single else X
        n_in = X.shape[1] if n_inputs is None else n_inputs
        if check_input:
            self._check_recall_input(X, n_in)
        if self.n_components_ == 0:
            mean = np.broadcast_to(self._mean_ini[n_in:], (len(X), self.dim - n_in)).copy()
            cov = np.broadcast_to(np.diag(self._sigma2[n_in:]), (len(X), self.dim - n_in, self.dim - n_in)).copy()
        else:
            # One component (every zoo entry, the defaults) skips the single-row route's checks altogether.
            many = self.n_components_ > 1 and len(X) == 1 and not return_cov
            mean = self._row_recall(X[0], int(n_in)) if many else None
            if mean is not None:
                mean, cov = mean[None], None
            else:
                terms = self._recall_terms(int(n_in), marginal=self.n_components_ > 1)
                mean, cov = _conditional(X, terms, self.sp_, return_cov)
        if single:
            mean = mean[0]
            cov = cov[0] if cov is not None else None
        return (mean, cov) if return_cov else mean

    def _marginal_log_joint(self, X: np.ndarray) -> np.ndarray:
        """``log p(x_o|j) + log p(j)`` over each row's observed entries, shape (n, K)."""
        out = np.empty((len(X), self.n_components_))
        log_prior = np.log(self.priors_)
        missing = np.isnan(X)
        full = ~missing.any(axis=1)
        if full.any():
            diff = X[full][:, None, :] - self.means_[None]  # (n, K, D)
            d2 = np.einsum("nki,kij,nkj->nk", diff, self.precisions_, diff)
            out[full] = -0.5 * (d2 + self.log_det_covariances_ + self.dim * _LOG_2PI) + log_prior
        for i in np.flatnonzero(~full):  # rows with their own marginal: a loop over rows, not over K
            observed = ~missing[i]
            diff = np.where(observed, X[i], 0.0) - self.means_
            d2, log_det = _marginal_mahalanobis(diff, self.precisions_, self.log_det_covariances_, observed)[:2]
            out[i] = -0.5 * (d2 + log_det + observed.sum() * _LOG_2PI) + log_prior
        return out

    def _check_samples(self, X: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        rows = np.array(X, dtype=float)
        rows = rows.reshape(1, -1) if rows.ndim == 1 else rows
        if rows.ndim != 2 or rows.shape[1] != self.dim:
            raise ValueError(f"expected an array of shape (n_samples, {self.dim}), got shape {rows.shape}")
        if np.isinf(rows).any() or np.isnan(rows).all(axis=1).any():
            raise ValueError("rows must be free of inf and have at least one observed (non-NaN) entry")
        if self.n_components_ == 0:
            raise ValueError("the model has no component yet: call learn() first")
        return rows

    def predict_proba(self, X: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Posteriors ``p(j|x)`` (eq. 3) from each row's observed entries.

        Parameters
        ----------
        X : array-like of shape (n_samples, dim)
            NaN marks a missing entry.

        Returns
        -------
        resp : ndarray of shape (n_samples, K)
        """
        log_joint = self._marginal_log_joint(self._check_samples(X))
        log_joint -= log_joint.max(axis=1, keepdims=True)
        resp = np.exp(log_joint)
        return resp / resp.sum(axis=1, keepdims=True)

    def score_samples(self, X: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Log density of the mixture (marginal over each row's observed entries).

        Parameters
        ----------
        X : array-like of shape (n_samples, dim)

        Returns
        -------
        log_prob : ndarray of shape (n_samples,)
        """
        log_joint = self._marginal_log_joint(self._check_samples(X))
        top = log_joint.max(axis=1)
        return top + np.log(np.exp(log_joint - top[:, None]).sum(axis=1))

    def _check_recall_input(self, X: np.ndarray, n_in: object) -> None:
        if X.ndim != 2:
            raise ValueError(f"x_in must have shape (n_inputs,) or (n_samples, n_inputs), got {X.ndim}-D input")
        if not isinstance(n_in, (int, np.integer)) or not 0 < n_in < self.dim:
            raise ValueError(f"n_inputs must be an integer in [1, {self.dim - 1}], got {n_in!r}")
        if X.shape[1] != n_in:
            raise ValueError(f"x_in has {X.shape[1]} inputs per row, expected n_inputs={n_in}")
        if not np.all(np.isfinite(X)):
            raise ValueError("x_in contains NaN or inf")

    def _recall_terms(self, n_in: int, marginal: bool = True) -> tuple[np.ndarray, ...]:
        """Conditional terms for inputs ``[:n_in]``, cached until the parameters change.

        Every update *replaces* the parameter arrays (never writes into them), so
        holding references and comparing identities is an exact staleness test.
        The fitted attributes are therefore read-only to users. ``marginal=False``: the input-marginal
        precision may be None (one component's recall); cached terms without it are rebuilt when a
        caller needs it.
        """
        cached = self._recall_cache
        if self._cache_is_current(cached, n_in) and (not marginal or cached[4][2] is not None):
            return cached[4]
        terms = _conditional_terms(self.means_, self.precisions_, self.log_det_covariances_, n_in, marginal)
        self._recall_cache = (n_in, self.means_, self.precisions_, self.log_det_covariances_, terms)
        return terms

    def _row_recall(self, x_in: np.ndarray, n_in: int) -> np.ndarray | None:
        """One row's conditional mean by :func:`_row_conditional`, or None to use the cached terms.

        The terms cost about three times the single-row route, and they pay off only when the same
        parameters serve further recalls (acting: every step of an episode) or the learn that follows
        (Q-learning's pass, whose update also patches them). So the first recall on new parameters takes
        the single-row route and the second builds the terms. Called with several components only
        (``recall`` keeps one component on the terms' route: its mean needs no posterior, and the zoo
        entries' bits stay as they were).
        """
        if self._cache_is_current(self._recall_cache, n_in):
            return None
        if self._cache_is_current(self._row_route_params, n_in):
            return None  # the second recall on these parameters: the terms will pay off
        self._row_route_params = (n_in, self.means_, self.precisions_, self.log_det_covariances_)
        return _row_conditional(x_in, self.means_, self.precisions_, self.log_det_covariances_, self.sp_)

    def _cache_is_current(self, cache: tuple | None, n_in: int | None = None) -> bool:
        """Whether ``cache`` (the recall cache, or the single-row route's record: both start with
        ``(n_in, means_, precisions_, log_det_covariances_)``) was built from the current parameter arrays
        (by identity), and for inputs ``[:n_in]`` when ``n_in`` is given."""
        return (
            cache is not None
            and (n_in is None or cache[0] == n_in)
            and cache[1] is self.means_
            and cache[2] is self.precisions_
            and cache[3] is self.log_det_covariances_
        )

    # ------------------------------------------------------------ state
    def get_state(self) -> dict[str, Any]:
        """Everything that defines the model, as numpy arrays and Python scalars: the constructor's
        arguments (``alpha`` as it is now), the fitted attributes and the counters.

        :meth:`from_state` rebuilds the same model; the derived caches are rebuilt on use.
        """
        state: dict[str, Any] = {}
        for name in _CONSTRUCTOR_ARGS:
            value = getattr(self, name)
            state[name] = np.array(value) if isinstance(value, (np.ndarray, list, tuple)) else value
        state.update({name: getattr(self, name).copy() for name in _FITTED})
        state.update({name: int(getattr(self, name)) for name in _COUNTERS})
        return state

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> IGMN:
        """The model :meth:`get_state` described, validated: a KeyError names a missing entry, a
        ValueError a bad one (its constructor arguments are checked as the constructor checks them)."""
        missing = [k for k in (*_CONSTRUCTOR_ARGS, *_FITTED, *_COUNTERS) if k not in state]
        if missing:
            raise KeyError(f"IGMN state is missing {missing}")
        model = cls(**{name: state[name] for name in _CONSTRUCTOR_ARGS})
        arrays = {name: np.array(state[name], dtype=np.float64) for name in _FITTED}
        k, dim = len(arrays["sp_"]), model.dim
        shapes = {"means_": (k, dim), "precisions_": (k, dim, dim), "log_det_covariances_": (k,), "v_": (k,)}
        for name, shape in shapes.items():
            if arrays[name].shape != shape:
                raise ValueError(f"IGMN state {name} has shape {arrays[name].shape}, expected {shape}")
        for name, value in arrays.items():
            if not np.all(np.isfinite(value)):
                raise ValueError(f"IGMN state {name} holds NaN or inf")
        if arrays["sp_"].ndim != 1 or np.any(arrays["sp_"] <= 0.0):
            raise ValueError("IGMN state sp_ must be positive posterior sums")
        precisions = arrays["precisions_"]
        if k and not np.array_equal(precisions, np.swapaxes(precisions, 1, 2)):
            raise ValueError("IGMN state precisions_ must be symmetric")
        try:
            np.linalg.cholesky(precisions)  # once per load: O(K D^3) is fine here
        except np.linalg.LinAlgError:
            raise ValueError("IGMN state precisions_ must be positive definite") from None
        for name, value in arrays.items():
            setattr(model, name, value)
        for name in _COUNTERS:
            if not (isinstance(state[name], (int, np.integer)) and state[name] >= 0):
                raise ValueError(f"IGMN state {name} must be a count, got {state[name]!r}")
            setattr(model, name, int(state[name]))
        return model

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_recall_cache"] = None  # derived data; keeps pickles small and comparable
        state["_row_route_params"] = None
        state["_masks_cache"] = {}
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.__dict__.setdefault("_row_route_params", None)  # a pickle of an older version has none

    def __repr__(self) -> str:
        return f"IGMN(dim={self.dim}, beta={self.beta}, n_components={self.n_components_})"
