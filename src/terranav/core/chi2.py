"""Quantiles of the chi-square distribution without importing :mod:`scipy.stats`.

``scipy.stats`` costs 0.3-1 s to import (most of it building the distributions'
docstrings); the gates of the filter and the consistency bounds of the metrics need only
the quantile function, which is one call into :mod:`scipy.special`.
"""

from __future__ import annotations

import numpy as np


def chi2_ppf(p, dof):
    """Quantile ``x`` with ``P(chi2(dof) <= x) = p``.

    Parameters
    ----------
    p : float or array_like
        Probability in [0, 1].
    dof : int or array_like
        Degrees of freedom (> 0).

    Returns
    -------
    float or ndarray
        ``2 P^-1(dof / 2, p)``, ``P^-1`` the inverse of the regularized lower incomplete
        gamma function (:func:`scipy.special.gammaincinv`): the formula, and so the
        values, of ``scipy.stats.chi2.ppf(p, dof)``.

    References
    ----------
    Abramowitz, M. and Stegun, I. A. (1972), Handbook of Mathematical Functions, 26.4.19
    (the chi-square distribution as an incomplete gamma function).
    """
    from scipy.special import gammaincinv

    return 2.0 * gammaincinv(np.asarray(dof, dtype=float) / 2.0, p)
