"""``impplan check``: run the chain on stored logs and compare every figure with expected values.

A check file (JSON or YAML) says which logs to use and how, and holds the expected figures
and their tolerances::

    {
      "chain": {
        "profile": null,
        "errors": {"log": "../walk-rough.mcap"},
        "identify": {"logs": ["../identify.mcap"], "axes": ["x", "y", "z"]},
        "plan": {"inertia_log": "../push-ros2-mcap", "b": [0.04, 0.04, 0.04, 0.52, 0.52, 0.52]},
        "replay": [{"log": "../push-ros2-mcap", "compare": ["low", "high"]}]
      },
      "tolerance": {"abs": 1e-10, "rel": 1e-7},
      "tolerances": {"identify.*.m": {"rel": 1e-5}},
      "expected": {"errors.x0_max.x": 0.0261833, ...}
    }

Paths are relative to the check file. A figure passes when ``|actual - expected| <= abs +
rel |expected|`` (booleans and counts compare exactly unless a tolerance says otherwise);
figures that appear or disappear fail too, until ``--update`` records them.
"""

from __future__ import annotations

import fnmatch
import json
import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impplan_cli.errors import ConfigError, ImpplanError, InputError
from impplan_cli.naming import AXES
from impplan_cli.report.jsonout import json_object

Figure = float | int | bool
CHAIN_KEYS = ("profile", "errors", "identify", "plan", "replay")
STEP_KEYS = {
    "errors": ("log", "percentile", "start", "end"),
    "identify": ("logs", "axes"),
    "plan": (
        "x0_max",
        "xdot0_max",
        "inertia_log",
        "inertia",
        "b",
        "bounds",
        "limits",
        "duration",
        "constraint",
        "zeta",
        "ts",
        "mdot",
        "margin",
    ),
    "replay": ("log", "compare", "name", "min_fit"),
}
"""What each step of a check's chain takes (``replay`` is a list of such steps)."""
DEFAULT_TOLERANCE = {"abs": 1e-10, "rel": 1e-7}


@dataclass(frozen=True)
class Diff:
    """A compared figure; ``status``: ``ok``, ``moved`` (out of tolerance), ``new``, ``missing``."""

    name: str
    expected: Figure | None
    actual: Figure | None
    abs_tol: float
    rel_tol: float
    status: str

    @property
    def delta(self) -> float | None:
        """``actual - expected`` for numbers (not booleans)."""
        if isinstance(self.expected, bool) or isinstance(self.actual, bool):
            return None
        if isinstance(self.expected, (int, float)) and isinstance(self.actual, (int, float)):
            return float(self.actual) - float(self.expected)
        return None

    @property
    def ok(self) -> bool:
        """Within tolerance."""
        return self.status == "ok"


@dataclass(frozen=True)
class CheckResult:
    """The figures of a run and their comparison with the expected ones."""

    path: Path
    actual: dict[str, Figure]
    diffs: tuple[Diff, ...]
    warnings: tuple[str, ...] = ()

    @property
    def passed(self) -> bool:
        """Every figure within its tolerance, none new or missing."""
        return all(d.ok for d in self.diffs)

    @property
    def changed(self) -> tuple[Diff, ...]:
        """Figures that differ at all from the expected value (within tolerance or not)."""
        return tuple(d for d in self.diffs if d.status != "ok" or d.actual != d.expected)

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``impplan check --json``."""
        return json_object(
            {
                "check": str(self.path),
                "pass": self.passed,
                "figures": len(self.actual),
                "failed": [d.name for d in self.diffs if not d.ok],
                "warnings": list(self.warnings),
                "changed": [
                    {
                        "name": d.name,
                        "expected": d.expected,
                        "actual": d.actual,
                        "delta": d.delta,
                        "abs_tol": d.abs_tol,
                        "rel_tol": d.rel_tol,
                        "status": d.status,
                    }
                    for d in self.changed
                ],
            }
        )


def load_check(path: str | Path) -> dict[str, Any]:
    """Read and validate a check file (JSON, or YAML by suffix)."""
    from impplan_cli.files.textfile import load_json, load_yaml

    path = Path(path)
    data = load_yaml(path) if path.suffix in {".yaml", ".yml"} else load_json(path)
    if not isinstance(data, Mapping) or not isinstance(data.get("chain"), Mapping):
        raise ConfigError("a check file needs a 'chain' mapping", path=path)
    if unknown := set(data) - {"chain", "tolerance", "tolerances", "expected", "comment"}:
        raise ConfigError(
            "unknown key in the check file", value=", ".join(sorted(unknown)), path=path
        )
    if unknown := set(data["chain"]) - set(CHAIN_KEYS):
        raise ConfigError(
            "unknown step in the check's chain",
            value=", ".join(sorted(unknown)),
            path=path,
            hint=f"steps are {', '.join(CHAIN_KEYS)}",
        )
    for name, step in data["chain"].items():
        _check_step(name, step, path)
    expected = data.get("expected", {})
    if expected is None:
        expected = {}
    if not isinstance(expected, Mapping):
        raise ConfigError("'expected' must map figure names to values", path=path)
    for name, value in expected.items():
        number = isinstance(value, int | float) and (
            isinstance(value, bool) or math.isfinite(value)
        )
        if not number:
            raise ConfigError(
                f"expected figure '{name}' must be a finite number or a boolean",
                value=repr(value),
                path=path,
            )
    _check_tolerance("tolerance", data.get("tolerance", {}), path)
    overrides = data.get("tolerances", {})
    if not isinstance(overrides, Mapping):
        raise ConfigError("'tolerances' must map figure patterns to tolerances", path=path)
    for pattern, tol in overrides.items():
        _check_tolerance(f"tolerances.{pattern}", tol, path)
    _check_required(data["chain"], path)
    return dict(data)


def _check_step(name: str, step: Any, path: Path) -> None:
    """A step of the chain is a mapping of the options it takes (``replay``: a list of them)."""
    if name == "profile":
        if step is not None and not isinstance(step, str):
            raise ConfigError("the chain's 'profile' must be a path", value=repr(step), path=path)
        return
    if name == "replay" and not isinstance(step, list):
        raise ConfigError(
            "the chain's 'replay' must be a list of mappings", value=repr(step), path=path
        )
    names: dict[str, str] = {}
    for one in step if name == "replay" else [step]:
        if not isinstance(one, Mapping):
            shape = "a list of mappings" if name == "replay" else "a mapping"
            raise ConfigError(f"the chain's '{name}' must be {shape}", value=repr(one), path=path)
        if unknown := set(one) - set(STEP_KEYS[name]):
            raise ConfigError(
                f"unknown option in the check's '{name}' step",
                value=", ".join(sorted(map(str, unknown))),
                path=path,
                hint=f"its options are {', '.join(STEP_KEYS[name])}",
            )
        if name == "plan":
            _check_plan_numbers(one, path)
        if name == "replay":
            _check_replay_name(one, names, path)
        if name == "replay" and "compare" in one:
            _check_compare(one["compare"], path)
        if name == "replay" and "min_fit" in one:
            from impplan_cli.api.replay_inputs import percentage

            if not percentage(one["min_fit"]):
                raise ConfigError(
                    "the check's replay step needs a percentage in [0, 100] for 'min_fit'",
                    value=repr(one["min_fit"]),
                    path=path,
                )
        _check_types(name, one, path)


def _check_compare(value: Any, path: Path) -> None:
    """A replay step's ``compare`` names gains ``impplan replay --compare`` takes (checked
    before any step runs, and named with the check file)."""
    from impplan_cli.api.replay_inputs import parse_gains

    for gains in [value] if isinstance(value, str) else value if isinstance(value, list) else []:
        if isinstance(gains, str):
            try:
                parse_gains(gains, option="the check's replay step's 'compare'")
            except ConfigError as err:
                raise ConfigError(err.what, value=err.value, hint=err.hint, path=path) from None


PATH_KEYS = ("log", "inertia_log", "bounds", "limits")
"""Step options that name a file (relative to the check file)."""
NUMBER_KEYS = ("percentile", "start", "end", "duration", "zeta", "ts", "margin", "min_fit")
"""Step options that are one finite number."""
NAMES_KEYS = ("logs", "axes", "compare")
"""Step options that are a name or a list of names."""
REQUIRED_KEYS = {"errors": ("log",), "identify": ("logs",), "replay": ("log",)}


def _check_required(chain: Mapping[str, Any], path: Path) -> None:
    """Each step has the options it cannot do without (a log to read)."""
    for name, step in chain.items():
        for one in step if name == "replay" else [step]:
            for key in REQUIRED_KEYS.get(name, ()):
                if isinstance(one, Mapping) and key not in one:
                    raise ConfigError(f"the check's '{name}' step needs '{key}'", path=path)


def _check_types(name: str, step: Mapping[str, Any], path: Path) -> None:
    """Each option of a step has the type it takes: a path, a number, names."""
    for key, value in step.items():
        if key in PATH_KEYS and not (isinstance(value, str) and value):
            bad = "a path (text)"
        elif key in NUMBER_KEYS and not (
            isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        ):
            bad = "a finite number"
        elif key in NAMES_KEYS and not (
            isinstance(value, str)
            or (isinstance(value, list) and all(isinstance(v, str) for v in value))
        ):
            bad = "a name or a list of names"
        else:
            continue
        raise ConfigError(
            f"the check's '{name}' step needs {bad} for '{key}'",
            value=repr(value)[:80],
            path=path,
        )


def replay_name(step: Mapping[str, Any]) -> str:
    """The name of a replay step's figures: its ``name``, or its log's name up to the first dot."""
    return str(step.get("name") or Path(str(step.get("log", ""))).name.split(".")[0])


def _check_replay_name(step: Mapping[str, Any], names: dict[str, str], path: Path) -> None:
    """A replay step's name is a plain word, and no two steps share one (the later's figures
    would replace the earlier's)."""
    if "name" in step and (
        not isinstance(step["name"], str) or not step["name"] or "." in step["name"]
    ):
        raise ConfigError(
            "the check's replay step needs a 'name' without dots",
            value=repr(step["name"]),
            path=path,
        )
    name = replay_name(step)
    if name in names:
        raise ConfigError(
            f"two replay steps are named {name!r}, so one's figures would hide the other's",
            value=f"{names[name]} and {step.get('log')}",
            path=path,
            hint="give each a distinct 'name'",
        )
    names[name] = str(step.get("log"))


def _check_plan_numbers(step: Mapping[str, Any], path: Path) -> None:
    """The plan step's scalar options are numbers in range (mdot: one or six of them)."""

    def number(value: Any) -> bool:
        return isinstance(value, (int, float)) and not isinstance(value, bool)

    ranges = {"zeta": "> 0", "ts": "> 0", "margin": "in [0, 1)"}
    for key, wanted in ranges.items():
        if key not in step:
            continue
        value = step[key]
        ok = number(value) and math.isfinite(value) and value >= 0
        ok = ok and (value < 1 if key == "margin" else value > 0)
        if not ok:
            raise ConfigError(
                f"the check's plan step needs a number {wanted} for '{key}'",
                value=repr(value),
                path=path,
            )
    if "mdot" in step:
        values = step["mdot"] if isinstance(step["mdot"], list) else [step["mdot"]]
        if len(values) not in (1, 6) or not all(number(v) and math.isfinite(v) for v in values):
            raise ConfigError(
                "the check's plan step needs one or six numbers for 'mdot' (kg/s)",
                value=repr(step["mdot"]),
                path=path,
            )


def _check_tolerance(where: str, tol: Any, path: Path) -> None:
    """A tolerance is ``{"abs": A, "rel": R}`` (either may be left out), finite and >= 0."""
    if not isinstance(tol, Mapping) or set(tol) - {"abs", "rel"}:
        raise ConfigError(
            f"'{where}' must be a mapping with abs and/or rel", value=str(tol), path=path
        )
    for key, value in tol.items():
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if not (number and math.isfinite(value) and value >= 0):
            raise ConfigError(
                f"'{where}.{key}' must be a finite number >= 0", value=repr(value), path=path
            )


def _flatten(prefix: str, value: Any, out: dict[str, Figure]) -> None:
    if isinstance(value, Mapping):
        for key, item in value.items():
            _flatten(f"{prefix}.{key}", item, out)
    elif isinstance(value, bool | int) or (isinstance(value, float) and math.isfinite(value)):
        out[prefix] = value


def _step(item: tuple[str, dict[str, Any]]) -> Any:
    """One step of a chain, where the work runs: ``(kind, options)`` -> its JSON."""
    from impplan_cli.api.errors import compute_errors
    from impplan_cli.api.identify import identify
    from impplan_cli.api.replay import replay_log

    kind, options = item
    try:
        if kind == "errors":
            return compute_errors(**options).to_json()
        if kind == "identify":
            return identify(**options).to_json()
        return replay_log(**options).to_json()
    except ImpplanError as err:  # raised by the caller, in the chain's order
        return err


def run_chain(
    spec: Mapping[str, Any],
    base: Path,
    warnings: list[str] | None = None,
    *,
    jobs: int | None = 1,
    scheduler: str | None = None,
) -> dict[str, Figure]:
    """Run the chain of a check file; returns its figures by dotted name. What makes a step's
    figures doubtful (the errors step's warnings) is appended to ``warnings``.

    The steps that do not wait on each other run at once, in ``jobs`` local processes (None:
    the cores here) or on a Dask scheduler's workers: errors beside identify, then, after
    the plan, every replay."""
    from impplan_cli.api.fleet.engine import estimate_s, open_pool
    from impplan_cli.api.plan import LogOptions, plan

    chain = spec["chain"]

    def rel(p: str | None) -> Path | None:
        return None if p is None else base / p

    def need(p: str) -> Path:
        return base / p

    profile = rel(chain.get("profile"))
    figures: dict[str, Figure] = {}
    x0 = xd0 = None
    first: list[tuple[str, dict[str, Any]]] = []
    if "errors" in chain:
        step = chain["errors"]
        first.append(
            (
                "errors",
                {
                    "log_path": need(step["log"]),
                    "profile": profile,
                    "percentile": step.get("percentile"),
                    "start_s": step.get("start"),
                    "end_s": step.get("end"),
                },
            )
        )
    if "identify" in chain:
        step = chain["identify"]
        first.append(
            (
                "identify",
                {
                    "log_paths": [need(p) for p in step["logs"]],
                    "profile": profile,
                    "axes": step.get("axes", ("x", "y", "z")),
                },
            )
        )
    size = max(len(first), len(chain.get("replay", [])))
    work = sum(
        estimate_s(list(o["log_paths"]) if k == "identify" else [o["log_path"]], k)
        for k, o in first
    ) + estimate_s([need(s["log"]) for s in chain.get("replay", [])], "replay")
    with (
        open_pool(
            jobs=jobs,
            scheduler=scheduler,
            items=size,
            work_s=work,
            preload=("impplan_cli.api.check",),
        ) as pool,
        tempfile.TemporaryDirectory(prefix="impplan-check-") as scratch,
    ):
        done = dict(_in_order(pool, first))
        if "errors" in done:
            js = done["errors"]
            x0 = np.array([js["x0_max"][a] for a in AXES])
            xd0 = np.array([js["xdot0_max"][a] for a in AXES])
            if warnings is not None:
                warnings.extend(f"errors step: {w}" for w in js["warnings"])
            _flatten(
                "errors",
                {"x0_max": js["x0_max"], "xdot0_max": js["xdot0_max"], "samples": js["samples"]},
                figures,
            )
        identified = None
        if "identify" in done:
            js = done["identify"]
            for axis, row in js["axes"].items():
                keep = {
                    k: row[k]
                    for k in ("m", "d_intrinsic", "fit_percent", "cv_fit_percent", "trials_used")
                    if k in row
                }
                _flatten(f"identify.{axis}", keep, figures)
            identified = Path(scratch) / "identified.json"
            identified.write_text(json.dumps(js))
        schedule = None
        if "plan" in chain:
            step = dict(chain["plan"])
            if x0 is None and "x0_max" not in step:
                raise ConfigError("the check's plan step needs an errors step or x0_max/xdot0_max")
            result = plan(
                x0_max=step.get("x0_max", x0),
                xdot0_max=step.get("xdot0_max", xd0),
                inertia_log=rel(step.get("inertia_log")),
                inertia=step.get("inertia"),
                b=step.get("b"),
                bounds=rel(step.get("bounds")),
                limits=rel(step.get("limits")),
                identified=identified,
                duration=step.get("duration"),
                constraint=step.get("constraint", "exact"),
                log_options=LogOptions(profile=profile) if profile else None,
                **{k: step[k] for k in ("zeta", "ts", "mdot", "margin") if k in step},
            )
            schedule = result.schedule
            for axis, row in result.axis_summary().items():
                _flatten(
                    f"plan.{axis}",
                    {
                        "d_min": row["d"][0],
                        "d_max": row["d"][1],
                        "k_min": row["k"][0],
                        "k_max": row["k"][1],
                        "at_limit": row["at_limit"],
                        "infeasible": row["infeasible"],
                        "peak_max": row["peak_max"],
                    },
                    figures,
                )
            figures["plan.feasible"] = result.feasible
        replays: list[tuple[str, dict[str, Any]]] = []
        for step in chain.get("replay", []):
            if schedule is None:
                raise ConfigError("the check's replay steps need a plan step")
            d_int = None
            if identified is not None:
                from impplan_cli.files.plan_inputs import load_identified

                d_int = load_identified(identified).d_intrinsic.tolist()
            options = {
                "log_path": need(step["log"]),
                "schedule": schedule,
                "profile": profile,
                "d_intrinsic": d_int,
                "compare": step.get("compare", ()),
                "min_fit": step.get("min_fit"),
            }
            replays.append((replay_name(step), options))
        for name, js in _in_order(
            pool, [("replay", o) for _, o in replays], [n for n, _ in replays]
        ):
            figures[f"replay.{name}.pass"] = js["pass"]
            for axis in AXES:
                row = js["axes"][axis]
                keep = {
                    k: row[k]
                    for k in (
                        "max_abs_error",
                        "worst_margin",
                        "violations",
                        "peak_force",
                        "rms_force",
                        "reconstruction_fit_percent",
                        "stability_ok",
                        "limits_ok",
                        "fit_ok",
                        "pass",
                    )
                }
                _flatten(f"replay.{name}.{axis}", keep, figures)
                for cmp_name, run in js["compare"].items():
                    keep = {k: run["axes"][axis][k] for k in ("max_abs_error", "peak_force")}
                    _flatten(f"replay.{name}.compare.{cmp_name}.{axis}", keep, figures)
    return figures


def _in_order(
    pool: Any, items: list[tuple[str, dict[str, Any]]], names: list[str] | None = None
) -> list[tuple[str, Any]]:
    """``(name, JSON)`` of each step run in ``pool``, in the chain's order (the first error
    in that order is the one raised, as when the steps ran one by one)."""
    from impplan_cli.api.fleet.engine import WorkerDied

    names = [kind for kind, _ in items] if names is None else names
    out: list[Any] = [None] * len(items)
    for i, js in pool.run(_step, items):
        out[i] = js
    for name, js in zip(names, out, strict=True):  # the first error in the chain's order
        if isinstance(js, WorkerDied):
            raise InputError(f"the check's {name} step: {js.message}")
        if isinstance(js, ImpplanError):
            raise js
    return list(zip(names, out, strict=True))


def _tolerance(name: str, spec: Mapping[str, Any]) -> tuple[float, float]:
    tol = dict(DEFAULT_TOLERANCE)
    tol.update(spec.get("tolerance", {}))
    for pattern, override in spec.get("tolerances", {}).items():
        if fnmatch.fnmatchcase(name, pattern):
            tol.update(override)
    return float(tol.get("abs", 0.0)), float(tol.get("rel", 0.0))


def compare(
    expected: Mapping[str, Figure], actual: Mapping[str, Figure], spec: Mapping[str, Any]
) -> tuple[Diff, ...]:
    """Compare every figure with its expected value."""
    diffs = []
    for name in sorted(set(expected) | set(actual)):
        a_tol, r_tol = _tolerance(name, spec)
        exp, act = expected.get(name), actual.get(name)
        if exp is None:
            status = "new"
        elif act is None:
            status = "missing"
        elif isinstance(exp, bool) or isinstance(act, bool):
            status = "ok" if exp == act else "moved"
        else:
            status = (
                "ok" if abs(float(act) - float(exp)) <= a_tol + r_tol * abs(float(exp)) else "moved"
            )
        diffs.append(Diff(name, exp, act, a_tol, r_tol, status))
    return tuple(diffs)


def check(path: str | Path, *, jobs: int | None = 1, scheduler: str | None = None) -> CheckResult:
    """Run the check file at ``path`` and compare; nothing is written. ``jobs`` and
    ``scheduler``: where its steps run (:func:`run_chain`)."""
    path = Path(path)
    spec = load_check(path)
    chain_warnings: list[str] = []
    actual = run_chain(spec, path.parent, chain_warnings, jobs=jobs, scheduler=scheduler)
    expected = spec.get("expected") or {}
    if not isinstance(expected, Mapping):
        raise ConfigError("'expected' must map figure names to values", path=path)
    names = set(expected) | set(actual)
    unused = [
        pattern
        for pattern in spec.get("tolerances", {})
        if not any(fnmatch.fnmatchcase(name, pattern) for name in names)
    ]
    warnings = tuple(chain_warnings) + tuple(
        f"the tolerance for '{pattern}' matches no figure, so it changes nothing "
        "(figures are named like errors.x0_max.x or identify.*.m)"
        for pattern in unused
    )
    return CheckResult(path, actual, compare(expected, actual, spec), warnings)


def update(result: CheckResult, *, force: bool = True) -> Path:
    """Rewrite the check file's expected values with the figures of ``result`` (JSON files)."""
    from impplan_cli.outputs import write_text

    if result.path.suffix in {".yaml", ".yml"}:
        raise ConfigError("--update rewrites JSON check files only", path=result.path)
    spec = load_check(result.path)
    spec["expected"] = dict(sorted(result.actual.items()))
    text = json.dumps(spec, indent=2) + "\n"
    return write_text(result.path, text, force=force, rewrites_input=True)
