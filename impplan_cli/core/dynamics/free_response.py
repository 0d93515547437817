"""The free response of ``m x'' + d x' + k x = 0`` in closed form, with its sensitivities.

For any damping ratio (under-, critically and over-damped) the response from
``x(0) = x0``, ``x'(0) = v0`` is linear in the initial conditions::

    x(t) = x0 h0(t) + v0 h1(t),
    h1(t) = e^{-σt} S(t),  h0(t) = e^{-σt} (C(t) + σ S(t)),

with ``σ = d / (2m)``, ``s = k/m - σ²`` and ``C = cos(√s t)``, ``S = sin(√s t)/√s``
(``cosh``/``sinh`` of ``√-s t`` when ``s < 0``; ``C = 1``, ``S = t`` at ``s = 0``). The
derivatives of ``h0`` and ``h1`` with respect to ``m`` and ``d`` are closed forms too
(:func:`basis_derivatives`), which the output-error fit uses as its Jacobian.

Also here: cumulative integration on (possibly non-uniform) sample times by piecewise
cubics, fourth-order accurate, as an explicit linear operator with its adjoint
(:class:`Integrator`), for the integrated form of the ODE.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_SERIES = 1e-2
"""Below this |s| t², the s-derivative of S is taken from its power series."""


def decaying_cos_sin(
    sigma: float | FloatArray, s: FloatArray, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``e^{-σt}``, ``e^{-σt} C`` and ``e^{-σt} S`` without overflow, for every sample
    (``σ`` one value or one per sample, ``s`` one per sample; C and S as in the module's
    docstring)."""
    e = np.exp(-sigma * t)
    w = np.sqrt(np.abs(s))
    wt = w * t
    under = s > 0  # then w > 0, and sin(w t) / w is accurate however small w is
    if under.all():
        return e, e * np.cos(wt), e * np.sin(wt) / w
    ec = np.empty_like(t)
    es = np.empty_like(t)
    u = under
    ec[u] = e[u] * np.cos(wt[u])
    es[u] = e[u] * np.sin(wt[u]) / w[u]
    o = ~under
    wo, to, eo, wto = w[o], t[o], e[o], wt[o]
    if np.ndim(sigma):
        sigma = np.broadcast_to(sigma, t.shape)[o]
    # Over-damped: combine exponentials so that neither factor overflows (w < σ when k > 0).
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        a = np.exp((wo - sigma) * to)
        b = np.exp(-(wo + sigma) * to)
        small = wto < 1e-4
        ec[o] = 0.5 * (a + b)
        es[o] = np.where(
            small, eo * to * (1.0 + wto * wto / 6.0), (a - b) / np.where(small, 1.0, 2 * wo)
        )
    return e, ec, es


def basis(
    m: float, d: float | FloatArray, k: FloatArray | float, t: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The responses ``h0`` to a unit initial position and ``h1`` to a unit initial velocity.

    Args:
        m: Mass, kg (kg m² on rotational axes); positive.
        d: Damping, N s/m (N m s/rad), one value or one per sample.
        k: Stiffness per sample (or one value), N/m (N m/rad).
        t: Times since the start of the free response, s.

    Returns:
        ``(h0, h1)``, each shaped like ``t``: h0 in m per m, h1 in m per (m/s).
    """
    t = np.asarray(t, dtype=float)
    sigma = d / (2.0 * m)
    s = np.broadcast_to(np.asarray(k, dtype=float) / m - sigma * sigma, t.shape)
    _, ec, es = decaying_cos_sin(sigma, s, t)
    return ec + sigma * es, es


def response(
    m: float, d: float, k: float, t: FloatArray, *, x0: float, v0: float = 0.0
) -> FloatArray:
    """Closed-form free response ``x(t)`` of ``m x'' + d x' + k x = 0``.

    Args:
        m: Mass, kg.
        d: Damping, N s/m.
        k: Stiffness, N/m.
        t: Times since release, s.
        x0: Initial position, m.
        v0: Initial velocity, m/s.
    """
    h0, h1 = basis(m, d, k, t)
    return np.asarray(x0 * h0 + v0 * h1)


def basis_derivatives(
    m: float, d: float | FloatArray, k: FloatArray, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``h0, h1`` and their partial derivatives with respect to ``m`` and ``d``.

    ``d`` is one value or one per sample (the derivative is then with respect to a common
    change of them all).

    Returns:
        ``(h0, h1, dh0_dm, dh1_dm, dh0_dd, dh1_dd)``, each shaped like ``t``.
    """
    sigma = d / (2.0 * m)
    k = np.broadcast_to(np.asarray(k, dtype=float), t.shape)
    s = k / m - sigma * sigma
    e, ec, es = decaying_cos_sin(sigma, s, t)
    h1 = es
    h0 = ec + sigma * es
    # e^{-σt} ∂S/∂s = e^{-σt} (t C - S) / (2 s), from its series where that cancels.
    small = np.abs(s) * t * t < _SERIES
    t3 = t**3
    series = e * (-t3 / 6.0 + s * t3 * t * t / 60.0 - s * s * t3 * t**4 / 1680.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = (t * ec - es) / (2.0 * np.where(small, 1.0, s))
    eq = np.where(small, series, exact)
    dh1_dsig = -t * es
    dh1_ds = eq
    dh0_dsig = -t * h0 + es
    dh0_ds = -0.5 * t * es + sigma * eq
    dsig_dm, dsig_dd = -sigma / m, 1.0 / (2.0 * m)
    ds_dm = (2.0 * sigma * sigma - k / m) / m
    ds_dd = -sigma / m
    return (
        h0,
        h1,
        dh0_dsig * dsig_dm + dh0_ds * ds_dm,
        dh1_dsig * dsig_dm + dh1_ds * ds_dm,
        dh0_dsig * dsig_dd + dh0_ds * ds_dd,
        dh1_dsig * dsig_dd + dh1_ds * ds_dd,
    )


def natural_frequency(m: float, k: float) -> float:
    """``omega_n = sqrt(k / m)``, rad/s."""
    return float(np.sqrt(k / m))


def damping_ratio(m: float, d: float, k: float) -> float:
    """``zeta = d / (2 sqrt(k m))``."""
    return float(d / (2.0 * np.sqrt(k * m)))


@dataclass(frozen=True, eq=False)
class Segments:
    """Several trials' samples laid end to end.

    Attributes:
        starts: (J,) index of each trial's first sample in the concatenation.
        counts: (J,) samples per trial.
        ids: (N,) the trial each sample belongs to.
    """

    starts: IntArray
    counts: IntArray

    @classmethod
    def from_counts(cls, counts: list[int] | IntArray) -> Segments:
        """Segments of the given lengths, in order."""
        c = np.asarray(counts, dtype=np.intp)
        starts = np.zeros(len(c), dtype=np.intp)
        np.cumsum(c[:-1], out=starts[1:])
        return cls(starts, c)

    @cached_property
    def ids(self) -> IntArray:
        """(N,) the trial each sample belongs to."""
        return np.repeat(np.arange(len(self.counts), dtype=np.intp), self.counts)

    @property
    def n(self) -> int:
        """Number of trials."""
        return len(self.counts)

    def sums(self, values: FloatArray) -> FloatArray:
        """Per-trial sums of ``values`` ((N,) or (N, P)) -> (J,) or (J, P)."""
        return np.asarray(np.add.reduceat(values, self.starts, axis=0))


class Integrator:
    """Cumulative integrals from each trial's first sample, as a linear operator ``L``.

    The integral over each sample interval is that of the cubic through four samples
    around it (the interval's two, one before and one after; shifted inwards at a
    trial's ends), so the cumulative integral is exact for cubics and fourth-order
    accurate in the sample period on smooth signals, on any sample times.

    Args:
        t: (N,) concatenated sample times, each trial starting anywhere.
        segments: Where each trial starts; every trial needs at least 4 samples.
    """

    def __init__(self, t: FloatArray, segments: Segments) -> None:
        from impplan_cli.core.dynamics import kernels  # compiled (numba): loaded on use only

        if np.any(segments.counts < 4):
            raise ValueError("every trial needs at least 4 samples to integrate")
        self._kernels = kernels
        self.segments = segments
        n = len(t)
        self._starts = np.ascontiguousarray(segments.starts, dtype=np.intp)
        self._counts = np.ascontiguousarray(segments.counts, dtype=np.intp)
        self._lo = np.empty(n, dtype=np.intp)
        self._w = np.empty((n, 4))
        kernels.cubic_weights_into(
            np.ascontiguousarray(t, dtype=np.float64), self._starts, self._counts, self._lo, self._w
        )

    def __call__(self, f: FloatArray) -> FloatArray:
        """``L f``: the cumulative integral of ``f`` ((N,) or (N, P)) from each trial's start."""
        return self._apply(self._kernels.cumulative_into, f)

    def adjoint(self, v: FloatArray) -> FloatArray:
        """``Lᵀ v``, for propagating noise through the integrals."""
        return self._apply(self._kernels.cumulative_adjoint_into, v)

    def _apply(self, kernel: Any, values: FloatArray) -> FloatArray:
        arr = np.ascontiguousarray(values, dtype=np.float64)
        if arr.ndim > 1:  # column by column
            cols = [self._apply(kernel, arr[:, j]) for j in range(arr.shape[1])]
            return np.column_stack(cols) if cols else np.empty(arr.shape)
        out = np.empty(len(arr))
        kernel(arr, self._starts, self._counts, self._lo, self._w, out)
        return out
