"""A deliberately direct IGMN in covariance form: ground truth and speed baseline.

:class:`NaiveIGMN` implements the same learning rule as :class:`sb3_qigmn.IGMN`
(see that module's docstring) by the textbook route: it keeps covariance
matrices, forms ``C_new = S C S + a a^T - b b^T`` explicitly, and inverts the
covariance (``np.linalg.inv``, ``np.linalg.slogdet``) whenever a precision or a
determinant is needed.  Marginals are covariance sub-blocks and conditionals are
``mu_t + C_ti C_ii^-1 (x_i - mu_i)``, so no code path is shared with the
precision-form estimator.  The tests compare the two; ``benchmarks/igmn_speed.py``
times the two.  O(K D^3) per update: not for real use.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2

__all__ = ["NaiveIGMN"]


class NaiveIGMN:
    """Covariance-form IGMN with explicit inversions (same parameters as ``IGMN``)."""

    def __init__(
        self,
        dim: int,
        sigma_ini: float | np.ndarray,
        beta: float = 0.1,
        *,
        novelty_dims: np.ndarray | list[int] | None = None,
        posterior_dims: np.ndarray | list[int] | None = None,
        alpha_dims: np.ndarray | list[int] | None = None,
        alpha: float = 0.1,
        covariance_update: str = "igmn",
        min_shrink: float = 0.1,
        variance_floor: float = 1e-8,
        missing_covariance: str = "keep",
        covariance_rate: str = "per_dim",
        mean_ini: float | np.ndarray = 0.0,
        max_components: int | None = None,
    ) -> None:
        self.dim = dim
        self.sigma2 = np.broadcast_to(np.asarray(sigma_ini, dtype=float) ** 2, (dim,)).copy()
        self.beta = beta
        self.novelty = np.zeros(dim, bool)
        self.novelty[np.arange(dim) if novelty_dims is None else np.asarray(novelty_dims, int)] = True
        self.posterior = np.ones(dim, bool)
        if posterior_dims is not None:
            self.posterior = np.zeros(dim, bool)
            self.posterior[np.asarray(posterior_dims, int)] = True
        self.alpha_mask = np.zeros(dim, bool)
        if alpha_dims is not None:
            self.alpha_mask[np.asarray(alpha_dims, int)] = True
        self.alpha = alpha
        self.covariance_update = covariance_update
        self.min_shrink = min_shrink
        self.max_precision = 1.0 / (variance_floor * self.sigma2)
        self.missing_covariance = missing_covariance
        self.covariance_rate = covariance_rate
        self.mean_ini = np.broadcast_to(np.asarray(mean_ini, dtype=float), (dim,)).copy()
        self.max_components = max_components
        self.means_ = np.empty((0, dim))
        self.covariances_ = np.empty((0, dim, dim))
        self.sp_ = np.empty(0)
        self.v_ = np.empty(0)
        self.n_pd_clipped_ = 0

    @property
    def n_components_(self) -> int:
        return len(self.sp_)

    def marginal_log_joint(self, x: np.ndarray) -> np.ndarray:
        """``log N(x_o; mu_o, C_oo) + log prior`` per component, from covariance sub-blocks."""
        o = ~np.isnan(x)
        c_oo = self.covariances_[:, o][:, :, o]
        e = x[o] - self.means_[:, o]
        d2 = np.einsum("ki,kij,kj->k", e, np.linalg.inv(c_oo), e)
        log_det = np.linalg.slogdet(c_oo)[1]
        return -0.5 * (d2 + log_det + o.sum() * np.log(2 * np.pi)) + np.log(self.sp_ / self.sp_.sum())

    def posteriors(self, x: np.ndarray) -> np.ndarray:
        lj = self.marginal_log_joint(x)
        p = np.exp(lj - lj.max())
        return p / p.sum()

    def conditional(self, x: np.ndarray, out_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mixture conditional mean and covariance of dims ``out_mask`` given the rest."""
        i, t = ~out_mask, out_mask
        c_ii = self.covariances_[:, i][:, :, i]
        c_ti = self.covariances_[:, t][:, :, i]
        c_tt = self.covariances_[:, t][:, :, t]
        gain = c_ti @ np.linalg.inv(c_ii)
        e = x[i] - self.means_[:, i]
        x_t = self.means_[:, t] + np.einsum("kti,ki->kt", gain, e)
        cov_t = c_tt - gain @ np.swapaxes(c_ti, 1, 2)
        xi = np.full(self.dim, np.nan)
        xi[i] = x[i]
        p = self.posteriors(xi)
        mean = p @ x_t
        second = np.einsum("k,ktu->tu", p, cov_t + x_t[:, :, None] * x_t[:, None, :])
        return mean, second - np.outer(mean, mean)

    def learn(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=float)
        miss = np.isnan(x)
        o = ~miss
        if self.n_components_ == 0:
            self._create(x, miss)
            return
        nov = self.novelty & o
        c_nn = self.covariances_[:, nov][:, :, nov]
        e_n = x[nov] - self.means_[:, nov]
        d2 = np.einsum("ki,kij,kj->k", e_n, np.linalg.inv(c_nn), e_n)
        capped = self.max_components is not None and self.n_components_ >= self.max_components
        if nov.any() and not capped and np.all(d2 >= chi2.ppf(1 - self.beta, nov.sum())):
            self._create(x, miss)
            return
        gate = np.where(self.posterior & o, x, np.nan) if (self.posterior & o).any() else x
        p = self.posteriors(gate)
        sp = self.sp_ + p
        rate = np.repeat((p / sp)[:, None], self.dim, axis=1)
        rate[:, self.alpha_mask] = (p * self.alpha)[:, None]
        e = np.where(o, x, 0.0) - self.means_
        e[:, miss] = 0.0
        mean_rate = rate.copy()
        if self.missing_covariance == "impute":
            # E[x_m - mu_m | x_o] = C_mo C_oo^-1 e_o, from covariance blocks
            c_mo = self.covariances_[:, miss][:, :, o]
            c_oo = self.covariances_[:, o][:, :, o]
            e[:, miss] = np.einsum("kmo,ko->km", c_mo @ np.linalg.inv(c_oo), e[:, o])
        else:
            mean_rate[:, miss] = 0.0
        cov_rate = rate.copy()
        if not self.alpha_mask.any() or self.covariance_rate == "max":
            cov_rate[:] = rate.max(axis=1, keepdims=True)
        elif self.covariance_rate == "min":
            cov_rate[:] = rate.min(axis=1, keepdims=True)
        decay = cov_rate.copy()
        if self.missing_covariance == "keep":
            decay[:, miss] = 0.0
        s = np.sqrt(1 - decay)
        c = self.covariances_ * s[:, :, None] * s[:, None, :]
        if self.missing_covariance == "impute" and miss.any():
            # E-step term: + D Cov(x_m | x_o) D on the missing block, Cov from covariance blocks
            c_mm = self.covariances_[:, miss][:, :, miss]
            c_mo = self.covariances_[:, miss][:, :, o]
            c_oo = self.covariances_[:, o][:, :, o]
            cond = c_mm - c_mo @ np.linalg.inv(c_oo) @ np.swapaxes(c_mo, 1, 2)
            d = np.sqrt(cov_rate[:, miss] * (1 - cov_rate[:, miss]))
            idx = np.flatnonzero(miss)
            c[:, idx[:, None], idx[None, :]] += d[:, :, None] * cond * d[:, None, :]
        if self.covariance_update == "igmn":
            a = np.sqrt(cov_rate) * (1 - cov_rate) * e
            b = cov_rate * e
        else:
            a = np.sqrt(cov_rate * (1 - cov_rate)) * e
            b = np.zeros_like(e)
        c = c + a[:, :, None] * a[:, None, :]
        r = np.einsum("ki,kij,kj->k", b, np.linalg.inv(c), b)
        r_max = 1 - self.min_shrink
        clip = r > r_max
        b[clip] *= np.sqrt(r_max / r[clip])[:, None]
        self.n_pd_clipped_ += int(clip.sum())
        c = c - b[:, :, None] * b[:, None, :]
        diag_prec = np.einsum("kii->ki", np.linalg.inv(c))
        g = np.sqrt(np.maximum(diag_prec / self.max_precision, 1.0))  # variance floor
        c = c * g[:, :, None] * g[:, None, :]
        self.covariances_ = c
        self.means_ = self.means_ + mean_rate * e
        self.sp_ = sp
        self.v_ = self.v_ + 1

    def _create(self, x: np.ndarray, miss: np.ndarray) -> None:
        mean = x.copy()
        if miss.any():
            mean[miss] = self.mean_ini[miss] if self.n_components_ == 0 else self.conditional(x, miss)[0]
        self.means_ = np.vstack([self.means_, mean])
        self.covariances_ = np.concatenate([self.covariances_, np.diag(self.sigma2)[None]])
        self.sp_ = np.append(self.sp_, 1.0)
        self.v_ = np.append(self.v_, 1.0)
