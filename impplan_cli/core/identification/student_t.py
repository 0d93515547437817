"""Quantiles of Student's t distribution, for the estimators' confidence intervals.

:func:`t_quantile` gives what ``scipy.stats.t.ppf(p, dof)`` gives (to about 1e-13
relative, 1e-12 as far out as p = 0.9999) for a whole number of degrees of freedom,
without importing scipy (about a quarter of a second of a command's start-up). Residual
degrees of freedom are whole.

- Many degrees of freedom (:data:`EXPANSION_DOF` or more): the Cornish-Fisher expansion of
  the quantile in powers of ``1/dof`` around the normal quantile (Abramowitz and Stegun
  26.7.5), whose first omitted term is below 1e-14 there;
- fewer: Newton's method on the distribution function, which for whole ``dof`` is a finite
  sum (Abramowitz and Stegun 26.7.3 and 26.7.4), from that expansion (or the closed forms
  at 1 and 2 degrees of freedom).
"""

from __future__ import annotations

import math
from statistics import NormalDist

EXPANSION_DOF = 1000
"""Degrees of freedom from which the expansion alone is used."""


def t_quantile(dof: int, p: float = 0.975) -> float:
    """The ``p`` quantile of Student's t with ``dof`` degrees of freedom.

    Args:
        dof: Degrees of freedom, a whole number >= 1.
        p: Probability, 0.5 <= p < 1.

    Raises:
        ValueError: ``dof`` below 1 or ``p`` outside [0.5, 1).
    """
    if dof < 1 or not 0.5 <= p < 1.0:
        raise ValueError(f"t quantile needs dof >= 1 and 0.5 <= p < 1, not {dof}, {p}")
    if dof == 1:
        return math.tan(math.pi * (p - 0.5))
    if dof == 2:
        q = 2.0 * p - 1.0
        return q * math.sqrt(2.0 / (1.0 - q * q))
    t = _expansion(NormalDist().inv_cdf(p), float(dof))
    if dof >= EXPANSION_DOF:
        return t
    log_norm = math.lgamma(0.5 * (dof + 1)) - math.lgamma(0.5 * dof) - 0.5 * math.log(dof * math.pi)
    for _ in range(100):
        # F is concave for t > 0: Newton's iterates approach the root from below.
        density = math.exp(log_norm - 0.5 * (dof + 1) * math.log1p(t * t / dof))
        step = (0.5 * (1.0 + _central(t, dof)) - p) / density
        t = max(t - step, 0.5 * t)
        if abs(step) <= 1e-10 * t:  # converging quadratically: what is left is below 1e-17
            break
    return t


def _expansion(z: float, nu: float) -> float:
    """The Cornish-Fisher expansion of the quantile at normal quantile ``z``, to ``1/nu⁴``."""
    z2 = z * z
    g1 = (z2 + 1.0) * z / 4.0
    g2 = ((5.0 * z2 + 16.0) * z2 + 3.0) * z / 96.0
    g3 = (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) * z / 384.0
    g4 = ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) * z / 92160.0
    return z + (g1 + (g2 + (g3 + g4 / nu) / nu) / nu) / nu


def _central(t: float, dof: int) -> float:
    """``P(|T| <= t)`` for whole ``dof`` >= 2, t >= 0 (Abramowitz and Stegun 26.7.3, 26.7.4)."""
    c = dof / (dof + t * t)  # cos² θ, θ = atan(t / sqrt(dof))
    sin = t / math.sqrt(dof + t * t)
    term = total = 1.0
    if dof % 2 == 0:
        for j in range(1, dof // 2):
            term *= c * (2 * j - 1) / (2 * j)
            total += term
        return sin * total
    for j in range(1, (dof - 1) // 2):
        term *= c * (2 * j) / (2 * j + 1)
        total += term
    theta = math.atan(t / math.sqrt(dof))
    return 2.0 / math.pi * (theta + sin * math.sqrt(c) * total)
