"""Chi-square consistency tests of the per-POI Kalman filter against the truth.

Used by the estimator tests and by the demo's mission report.

NEES (normalised estimation error squared). For POI i at instant k, ``z = (x - m) / sqrt(P)``
with x the truth, m and P the posterior mean and variance. If the filter is consistent, each z
is N(0, 1), POIs are independent, but one POI's z are correlated in time: the posterior error
follows ``e_k = a_k e_{k-1} + noise`` with ``a_k = 1 - gain_k`` at a measured instant and 1
otherwise, so ``corr(z_j, z_k) = prod_{j<m<=k} a_m sqrt(P_j / P_k)``. The sum
``s = sum z^2`` over n terms then has mean n and variance ``2 tr(C^2)`` (C the correlation
matrix), not ``2 n``; its distribution is approximated by Satterthwaite's scaled chi-square
``g chi2(h)`` with ``g = tr(C^2) / n`` and ``h = n^2 / tr(C^2)`` effective degrees of freedom
(the same first two moments). Treating the terms as independent (chi2(n), the textbook
single-run test) would make the interval several times too narrow here.

NIS (normalised innovation squared). Innovations ``z_k - m_{k-1}`` of a consistent filter are
independent N(0, P_prior + v): their normalised squares sum to an exact chi2(M), M the number of
measurements.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2


@dataclass(frozen=True)
class ChiSquareCheck:
    """A statistic, its chi-square interval at ``confidence`` (two-sided), and the degrees."""

    statistic: float
    terms: int
    dof: float
    scale: float
    lower: float
    upper: float
    confidence: float

    @property
    def passed(self) -> bool:
        """True when the statistic lies inside the interval."""
        return self.lower <= self.statistic <= self.upper

    @property
    def mean(self) -> float:
        """The statistic per term (1 when consistent)."""
        return self.statistic / self.terms

    def __str__(self) -> str:
        """One line: statistic, terms, mean and interval."""
        return (f"{self.statistic:.1f} over {self.terms} terms (mean {self.mean:.3f}), "
                f"{self.confidence:.0%} interval [{self.lower:.1f}, {self.upper:.1f}] "
                f"= {self.scale:.3f} chi2({self.dof:.1f})")


def nees_check(
    truth: np.ndarray, mean: np.ndarray, variance: np.ndarray, contraction: np.ndarray,
    confidence: float = 0.99,
) -> ChiSquareCheck:
    """NEES over arrays (K, N): truth, posterior mean and variance, contraction a_k (module).

    ``contraction`` is ``1 - gain`` at a measured instant (``posterior / prior`` variance) and
    1 otherwise.
    """
    truth, mean, variance, a = (np.asarray(x, dtype=float) for x in
                                (truth, mean, variance, contraction))
    statistic = float(np.sum((truth - mean) ** 2 / variance))
    terms = truth.size
    # tr(C^2) = sum_k (1 + 2 sum_{j<k} C_jk^2), with R_k = P_k + a_k^2 R_{k-1}
    trace = 0.0
    r = np.zeros(truth.shape[1])
    for k in range(truth.shape[0]):
        r = variance[k] + (a[k] ** 2) * r if k else variance[k].copy()
        trace += float(np.sum(1.0 + 2.0 * (r - variance[k]) / variance[k]))
    scale, dof = trace / terms, terms**2 / trace
    alpha = 1.0 - confidence
    return ChiSquareCheck(statistic, terms, dof, scale, scale * chi2.ppf(alpha / 2, dof),
                          scale * chi2.ppf(1 - alpha / 2, dof), confidence)


def nis_check(
    innovations: np.ndarray, innovation_variances: np.ndarray, confidence: float = 0.99
) -> ChiSquareCheck:
    """NIS over all measurements: exact chi2(M)."""
    nu = np.asarray(innovations, dtype=float)
    s = np.asarray(innovation_variances, dtype=float)
    statistic = float(np.sum(nu * nu / s))
    terms = nu.size
    alpha = 1.0 - confidence
    return ChiSquareCheck(statistic, terms, float(terms), 1.0, chi2.ppf(alpha / 2, terms),
                          chi2.ppf(1 - alpha / 2, terms), confidence)
