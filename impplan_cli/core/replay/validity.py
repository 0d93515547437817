"""Whether a replay can be trusted: its residual against the log, judged against the log's noise.

The replay under the logged gains, driven by the reconstructed input, should give back the
logged error. What it cannot give back is the sensor noise (the reconstruction smooths it
away) and any force the reconstruction does not resolve. A fit percentage alone mixes the
two: on an axis whose error is a few times the noise, an exact model fits at 50 %. Here the
residual ``x_log - x_replay`` is compared with the noise level estimated from the log itself
(as system identification tools judge a model by its residual against the noise): an axis is
trusted when the fit is high, or when the residual is no larger than the noise explains.

The noise is estimated from third differences, which cancel any signal that is smooth at the
sampling rate (a quadratic exactly) and keep white noise with variance ``20 sigma^2``; the
median absolute deviation makes the estimate robust to the few samples where the signal
itself jumps (touchdowns, impacts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

NOISE_RATIO_MAX = 2.5
"""A residual RMS up to this many times the noise's is explained by the noise. With the exact
model, white noise and the fitted initial state, the residual of the default reconstruction is
0.9 to 1.1 times the noise on the sample logs (4 s and 12 s); a missed force shows well above it."""

_MAD_TO_SIGMA = 1.0 / 0.6744897501960817
_THIRD_DIFF_GAIN = np.sqrt(20.0)  # 1 + 9 + 9 + 1: the third difference of white noise


def noise_sigma(x: ArrayLike, valid: ArrayLike | None = None) -> FloatArray:
    """Per column, the standard deviation of the white noise on ``x``, m (rad).

    Args:
        x: (N, T) samples.
        valid: (N,) samples to use; a third difference that spans an invalid sample is left out.

    Returns:
        (T,) the estimate; 0 with fewer than 8 usable differences.
    """
    x_ = np.asarray(x, np.float64)
    use = np.ones(len(x_), bool) if valid is None else np.asarray(valid, bool)
    if len(x_) < 4:
        return np.zeros(x_.shape[1:])
    third = x_[3:] - 3.0 * x_[2:-1] + 3.0 * x_[1:-2] - x_[:-3]
    ok = use[3:] & use[2:-1] & use[1:-2] & use[:-3]
    third = third[ok]
    if len(third) < 8:
        return np.zeros(x_.shape[1:])
    mad = np.median(np.abs(third - np.median(third, axis=0)), axis=0)
    return np.asarray(mad * _MAD_TO_SIGMA / _THIRD_DIFF_GAIN, np.float64)


@dataclass(frozen=True)
class Validity:
    """How far a replay reproduces its log, per axis.

    Attributes:
        fit: (T,) NRMSE fit of the replay to the log, %; NaN where the log does not move.
        residual_rms: (T,) RMS of ``x_log - x_replay`` over the valid samples, m (rad).
        noise_rms: (T,) the sensor noise estimated from the log, m (rad).
        min_fit: The fit above which an axis is trusted whatever its residual, %.
        noise_ratio_max: The residual-to-noise ratio up to which an axis is trusted.
    """

    fit: FloatArray
    residual_rms: FloatArray
    noise_rms: FloatArray
    min_fit: float
    noise_ratio_max: float = NOISE_RATIO_MAX

    @property
    def noise_ratio(self) -> FloatArray:
        """(T,) ``residual_rms / noise_rms``; inf where no noise was found and a residual was."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = self.residual_rms / self.noise_rms
        return np.asarray(np.where(self.residual_rms > 0, ratio, 0.0), np.float64)

    @property
    def fit_ok(self) -> NDArray[np.bool_]:
        """(T,) the fit reaches ``min_fit`` (or the log does not move: nothing to reproduce)."""
        return np.asarray(np.isnan(self.fit) | (self.fit >= self.min_fit))

    @property
    def noise_ok(self) -> NDArray[np.bool_]:
        """(T,) the residual is no larger than the noise explains."""
        return np.asarray(self.noise_ratio <= self.noise_ratio_max)

    @property
    def trusted(self) -> NDArray[np.bool_]:
        """(T,) the replay reproduces the log: a high fit, or a residual within the noise."""
        return np.asarray(self.fit_ok | self.noise_ok)

    def reason(self, j: int) -> str:
        """Why column ``j`` is trusted or not, in a few words."""
        fit, ratio = self.fit[j], self.noise_ratio[j]
        fit_text = "the log does not move" if np.isnan(fit) else f"fit {fit:.0f} %"
        ratio_text = f"residual {ratio:.1f} x the noise"
        if self.fit_ok[j]:
            return f"{fit_text} >= {self.min_fit:g} %"
        if self.noise_ok[j]:
            return f"{fit_text}, but {ratio_text} (<= {self.noise_ratio_max:g}): the rest is noise"
        return (
            f"{fit_text} < {self.min_fit:g} % and {ratio_text} (> {self.noise_ratio_max:g}): "
            "the replay does not reproduce the log"
        )


def validity(
    reference: ArrayLike,
    residual2: ArrayLike,
    fit: ArrayLike,
    valid: ArrayLike,
    *,
    min_fit: float,
    noise_ratio_max: float = NOISE_RATIO_MAX,
) -> Validity:
    """The :class:`Validity` of a replay from its residual's sum of squares.

    Args:
        reference: (N, T) the logged error.
        residual2: (T,) ``Σ (x_log - x_replay)²`` over the valid samples.
        fit: (T,) the fit, %.
        valid: (N,) the valid samples.
        min_fit: Fit above which an axis is trusted, %.
        noise_ratio_max: Residual-to-noise ratio up to which an axis is trusted.
    """
    use = np.asarray(valid, bool)
    count = max(int(use.sum()), 1)
    rms = np.sqrt(np.asarray(residual2, np.float64) / count)
    return Validity(
        fit=np.asarray(fit, np.float64),
        residual_rms=np.asarray(rms, np.float64),
        noise_rms=noise_sigma(reference, use),
        min_fit=float(min_fit),
        noise_ratio_max=float(noise_ratio_max),
    )
