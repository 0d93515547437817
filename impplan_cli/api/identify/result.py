"""What :func:`~impplan_cli.api.identify.identify` returns: per axis both estimates, the
trials used and rejected, and each log's contribution; their JSON (SI units)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.core.identification.fit import AxisIdentification, Estimate, fit_percent, same_k
from impplan_cli.core.identification.trials import Detection, Rejection, Trial, TrialSpan
from impplan_cli.logs.recover import Recovery
from impplan_cli.naming import TRANSLATIONAL, unit
from impplan_cli.report.jsonout import json_object
from impplan_cli.signals.load import recovered_json, source_notes

CORRELATED_RESIDUALS = 0.5
"""Lag-1 autocorrelation of the residuals above which their intervals are warned about (white
noise gives about 0; an AR(1) noise of this correlation makes a mean's interval 1.7x too narrow)."""

METHOD = (
    "joint least squares over all trials of an axis (one m and one d_intrinsic, per-trial "
    "initial conditions) of m x'' + d_intrinsic x' + k x = 0 with k known: an integrated-ODE "
    "linear estimate (no initial guess) refined by output error on the closed-form free "
    "responses (Levenberg-Marquardt); m, d_intrinsic and the fits are the "
    "output-error estimate, both estimates are under 'linear' and 'output_error'"
)


@dataclass(frozen=True)
class LogTrials:
    """What one log contributed.

    Attributes:
        path: The log.
        origin: Where its trials came from: ``table``, ``events``, ``gains`` or ``none``.
        detection: Its accepted and rejected trials.
        duration_s: Its time axis, 0 .. this, s.
        signals: The topics that served each signal.
        notes: Remarks on events that could not be used.
        recovered: What was read of the log where it is not whole.
    """

    path: Path
    origin: str
    detection: Detection
    duration_s: float
    signals: dict[str, Any]
    notes: tuple[str, ...] = ()
    recovered: tuple[Recovery, ...] = ()


@dataclass(frozen=True)
class AxisResult:
    """One axis's identification.

    Attributes:
        axis: The axis.
        fit: Both estimates on the accepted trials.
        rejected: The axis's rejected trials.
        mass: The fixed mass, when given.
    """

    axis: str
    fit: AxisIdentification
    rejected: tuple[Rejection, ...]
    mass: float | None = None

    @property
    def best(self) -> Estimate:
        """The recommended estimate: the output-error refinement."""
        return self.fit.output_error

    @property
    def trials(self) -> tuple[Trial, ...]:
        """The accepted trials, in fit order."""
        return tuple(t for t in self.fit.trials if isinstance(t, Trial))

    @cached_property
    def residual_lag1(self) -> float:
        """Lag-1 autocorrelation of the output-error residuals, pooled over the trials (each
        trial's own neighbours only): about 0 for white sensor noise, which the intervals
        assume; NaN without residuals."""
        best = self.best
        num = den = 0.0
        for i, tr in enumerate(self.fit.trials):
            r = np.asarray(tr.x, np.float64) - best.fitted[i]
            num += float(np.dot(r[1:], r[:-1]))
            den += float(np.dot(r, r))
        return num / den if den > 0 else math.nan

    def to_json(self, sources: Sequence[Path]) -> dict[str, Any]:
        """The axis entry of the result JSON."""
        best = self.best
        axis = self.axis
        out: dict[str, Any] = {
            "m": best.m,
            "m_ci95": list(best.m_ci95),
            "d_intrinsic": best.d_intrinsic,
            "d_intrinsic_ci95": list(best.d_intrinsic_ci95),
            "fit_percent": best.fit_percent,
            "cv_fit_percent": None if best.cv is None else best.cv.fit_percent,
            "trials_used": len(self.fit.trials),
            "trials_rejected": [_rejection_json(r, sources) for r in self.rejected],
            "m_fixed": best.m_fixed,
            "residual_rms": best.sigma,
            "residual_lag1": self.residual_lag1,
            "k_values": list(self.fit.k_values),
            "d_c_values": self.d_c_values,
            **self._d_total(),
            "by_d_c": self._by_d_c(),
            "protocols": self.protocols,
            "linear": _estimate_json(self.fit.linear),
            "output_error": _estimate_json(best),
            "by_k": self._by_k(),
            "trials": self._trials_json(sources),
            "units": {
                "m": unit("m", axis),
                "d_intrinsic": unit("d", axis),
                "k": unit("k", axis),
                "x": "m" if axis in TRANSLATIONAL else "rad",
                "omega_n": "rad/s",
            },
        }
        return out

    @property
    def d_c_values(self) -> list[float]:
        """The distinct controller damping gains of the accepted trials, ascending."""
        return sorted({float(getattr(tr, "d_c", 0.0)) for tr in self.fit.trials})

    @property
    def protocols(self) -> dict[str, int]:
        """Accepted trials per protocol that found them."""
        return dict(Counter(getattr(tr, "protocol", "hold") for tr in self.fit.trials))

    def d_total(self, d_c: float) -> tuple[float, tuple[float, float]]:
        """The total damping ``d_intrinsic + d_c`` and its 95 % interval (d_c is known)."""
        best = self.best
        lo, hi = best.d_intrinsic_ci95
        return best.d_intrinsic + d_c, (lo + d_c, hi + d_c)

    def _d_total(self) -> dict[str, Any]:
        values = self.d_c_values
        if len(values) != 1:  # one total per d_c: see by_d_c
            return {"d_total": None, "d_total_ci95": None}
        total, ci = self.d_total(values[0])
        return {"d_total": total, "d_total_ci95": list(ci)}

    def _by_d_c(self) -> list[dict[str, Any]]:
        rows = []
        for d_c in self.d_c_values:
            total, ci = self.d_total(d_c)
            count = sum(float(getattr(tr, "d_c", 0.0)) == d_c for tr in self.fit.trials)
            rows.append({"d_c": d_c, "trials": count, "d_total": total, "d_total_ci95": list(ci)})
        return rows

    def _by_k(self) -> list[dict[str, Any]]:
        best = self.best
        rows = []
        cv = {} if best.cv is None else {k: fit for k, fit, _, _ in best.cv.by_k}
        for k in self.fit.k_values:
            idx = [i for i, tr in enumerate(self.fit.trials) if same_k(tr.k, k)]
            y = np.concatenate([self.fit.trials[i].x for i in idx])
            f = np.concatenate([best.fitted[i] for i in idx])
            implied = best.implied(k)
            rows.append(
                {
                    "k": k,
                    "trials": len(idx),
                    "zeta": implied.zeta,
                    "zeta_ci95": list(implied.zeta_ci95),
                    "omega_n": implied.omega_n,
                    "omega_n_ci95": list(implied.omega_n_ci95),
                    "fit_percent": fit_percent(y, f),
                    "cv_fit_percent": cv.get(k),
                }
            )
        return rows

    def _trials_json(self, sources: Sequence[Path]) -> list[dict[str, Any]]:
        lin, best = self.fit.linear, self.best
        rows = []
        for i, tr in enumerate(self.fit.trials):
            resid = tr.x - best.fitted[i]
            row: dict[str, Any] = {
                "k": tr.k,
                "x0": float(best.x0[i]),
                "xdot0": float(best.xdot0[i]),
                "samples": len(tr.t),
                "fit_percent": float(best.trial_fit_percent[i]),
                "fit_percent_linear": float(lin.trial_fit_percent[i]),
                "residual_rms": float(np.sqrt(np.mean(resid * resid))),
                "residual_max": float(np.max(np.abs(resid))),
            }
            if isinstance(tr, Trial):
                row.update(_span_json(tr.span, sources))
                row["release"] = tr.release_s
                row["end"] = tr.end_s
                row["protocol"] = tr.protocol
            rows.append(row)
        return rows


@dataclass(frozen=True)
class IdentifyResult:
    """The identification of every axis that had trials.

    Attributes:
        axes: Per identified axis (in axis order), its result.
        logs: What each log contributed.
        skipped: Axes asked for but not identified, and why.
        method: How the estimates were made.
    """

    axes: dict[str, AxisResult]
    logs: tuple[LogTrials, ...]
    skipped: dict[str, str] = field(default_factory=dict)
    method: str = METHOD

    def __repr__(self) -> str:
        axes = "; ".join(
            f"{axis}: m {res.best.m:.4g} {unit('m', axis)}, d_intrinsic "
            f"{res.best.d_intrinsic:.4g} {unit('d', axis)}, fit {res.best.fit_percent:.1f} %, "
            f"{len(res.fit.trials)} trials"
            for axis, res in self.axes.items()
        )
        skipped = f"; skipped {', '.join(self.skipped)}" if self.skipped else ""
        return f"IdentifyResult({axes or 'no axis'}{skipped})"

    @property
    def warnings(self) -> list[str]:
        """What limits the trust in the estimates: residuals correlated from sample to sample
        (filtered odometry, or forces the model leaves out), under which the intervals, made
        for white noise, are too narrow."""
        out = []
        for log in self.logs:
            out += [f"{log.path.name}: {r.note}" for r in log.recovered]
            out += [f"{log.path.name}: {note}" for note in source_notes(log.signals)]
        for axis, res in self.axes.items():
            if not res.best.converged:
                out.append(
                    f"the output-error fit on {axis} stopped at its cap of {res.best.nfev} "
                    "function evaluations before converging: its m and d_intrinsic are those "
                    "reached then (compare them with the linear estimate)"
                )
            rho = res.residual_lag1
            if rho > CORRELATED_RESIDUALS:
                widen = math.sqrt((1 + rho) / (1 - rho)) if rho < 1 else math.inf
                out.append(
                    f"the residuals on {axis} are correlated (lag-1 autocorrelation {rho:.2f}): "
                    "its 95 % intervals assume white position noise and may be too narrow, by "
                    f"up to about {widen:.1f}x for noise of that correlation (filtered odometry, "
                    "or forces the model leaves out)"
                )
        return out

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan identify --json`` and ``-o RESULT.json`` (SI units)."""
        paths = [log.path for log in self.logs]
        return json_object(
            {
                "axes": {axis: res.to_json(paths) for axis, res in self.axes.items()},
                "method": self.method,
                "source": [
                    {
                        "log": str(log.path),
                        "trials_from": log.origin,
                        "trials_found": len(log.detection.trials) + len(log.detection.rejected),
                        "trials_accepted": len(log.detection.trials),
                        "protocols": dict(Counter(tr.protocol for tr in log.detection.trials)),
                        "duration": log.duration_s,
                        "signals": log.signals,
                        "notes": list(log.notes),
                    }
                    for log in self.logs
                ],
                "skipped": dict(self.skipped),
                "warnings": self.warnings,
                "recovered": [
                    entry for log in self.logs for entry in recovered_json(log.path, log.recovered)
                ],
            }
        )


def _span_json(span: TrialSpan, sources: Sequence[Path]) -> dict[str, Any]:
    return {
        "axis": span.axis,
        "trial": span.label,
        "log": str(sources[span.source]) if span.source < len(sources) else None,
        "origin": span.origin,
        "start": span.start_s,
        "k": span.k,
        "d_c": span.d_c,
        "x0_nominal": span.x0,
    }


def _rejection_json(rej: Rejection, sources: Sequence[Path]) -> dict[str, Any]:
    out = _span_json(rej.span, sources)
    out.update({"end": rej.span.end_s, "reason": rej.reason, "detail": rej.detail})
    return out


def _estimate_json(est: Estimate) -> dict[str, Any]:
    return {
        "m": est.m,
        "m_ci95": list(est.m_ci95),
        "d_intrinsic": est.d_intrinsic,
        "d_intrinsic_ci95": list(est.d_intrinsic_ci95),
        "m_fixed": est.m_fixed,
        "fit_percent": est.fit_percent,
        "cv_fit_percent": None if est.cv is None else est.cv.fit_percent,
        "cv_by_k": []
        if est.cv is None
        else [
            {"k": k, "fit_percent": fit, "m": m, "d_intrinsic": d} for k, fit, m, d in est.cv.by_k
        ],
        "residual_rms": est.sigma,
        "dof": est.dof,
        "function_evaluations": est.nfev,
        "converged": est.converged,
    }
