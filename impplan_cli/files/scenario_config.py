"""The parameters of ``impplan simulate``: packaged defaults, ``--config`` overrides, checks.

The defaults live in ``impplan_cli/data/scenarios.yaml``: a ``defaults`` section shared by
all scenarios and one section per scenario. A ``--config`` file has the same shape and holds
only the keys to change. Every key of an override must exist in the defaults (so a typo is
an error, not a silently ignored setting), every value must have the type of the default,
and the values are checked for range; the first problem is a :class:`ConfigError` naming
the key, e.g. ``walk-rough.robot.m``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from impplan_cli.core.simulation.scenarios import SCENARIOS
from impplan_cli.errors import ConfigError
from impplan_cli.naming import AXES
from impplan_cli.outputs import note_input

MAX_VALUE = 1e9
"""The largest magnitude of a simulation parameter other than a time: far above any robot's
(kg, N/m, N s), far below where the model's products overflow."""
MAX_SAMPLES = 50_000_000
"""The most samples a simulated log may have: about 35 h at 400 Hz, some 9 GB while it is built
(about 170 bytes a sample); far longer is a mistyped duration (1e9 s would need terabytes)."""

ITEM_SCHEMAS: dict[str, dict[str, Any]] = {
    "step_forces": {"axis": "x", "start_s": 0.0, "duration_s": 1.0, "force": 0.0},
    "obstacles": {
        "axis": "x",
        "start_s": 0.0,
        "end_s": 1.0,
        "stiffness": 1.0,
        "surface": 0.0,
        "side": 1.0,
        "ramp_s": 0.5,
    },
}
"""The keys and value types of the entries of list-valued settings."""

ITEM_DEFAULTS: dict[str, dict[str, Any]] = {"step_forces": {}, "obstacles": {"ramp_s": 0.5}}
"""Keys of list entries that may be left out, and their values."""


def default_document() -> dict[str, Any]:
    """The packaged defaults file, parsed."""
    from impplan_cli.files.textfile import parse_yaml

    text = resources.files("impplan_cli").joinpath("data/scenarios.yaml").read_text("utf-8")
    doc = parse_yaml(text, path="impplan_cli/data/scenarios.yaml")
    assert isinstance(doc, dict)
    return doc


def load_override(path: str | Path) -> dict[str, Any]:
    """Parse a ``--config`` file.

    Raises:
        ConfigError: Missing, unreadable, not YAML, or not a mapping at the top.
    """
    from impplan_cli.errors import InputError
    from impplan_cli.files.textfile import parse_yaml, read_text

    path = Path(path)
    note_input(path)
    try:
        text = read_text(path)
    except InputError as err:
        raise ConfigError("cannot read the config file", value=err.value, path=path) from None
    doc = parse_yaml(text, path=path)
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ConfigError(
            "config must be a mapping of sections",
            value=type(doc).__name__,
            hint=f"use sections named defaults or {', '.join(SCENARIOS)}",
            path=path,
        )
    return doc


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``over`` key by key; nested mappings merge, other values replace."""
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def scenario_config(
    name: str,
    *,
    config: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    seed: int | None = None,
    duration_s: float | None = None,
) -> dict[str, Any]:
    """The effective, checked parameters of scenario ``name``.

    Args:
        name: A scenario name.
        config: A ``--config`` override file.
        overrides: Overrides of the same shape as a config file, applied after ``config``.
        seed: Overrides ``seed``.
        duration_s: Overrides ``duration_s``, s.

    Raises:
        ConfigError: Unknown scenario, unknown key, wrong type or out-of-range value.
    """
    if name not in SCENARIOS:
        raise ConfigError(
            "unknown scenario", value=name, hint=f"known scenarios: {', '.join(SCENARIOS)}"
        )
    doc = default_document()
    schema = merge(doc["defaults"], doc[name])
    cfg = schema
    path = None if config is None else Path(config)
    layers: list[tuple[Mapping[str, Any], Path | None]] = []
    if path is not None:
        layers.append((load_override(path), path))
    if overrides:
        layers.append((overrides, None))
    for override, where in layers:
        for section in override:
            if section != "defaults" and section not in SCENARIOS:
                raise ConfigError(
                    f"unknown section {section}",
                    hint=f"sections are defaults, {', '.join(SCENARIOS)}",
                    path=where,
                )
        for section in ("defaults", name):
            part = override.get(section)
            if part is None:
                continue
            if not isinstance(part, Mapping):
                raise ConfigError(
                    f"section {section} must be a mapping", value=type(part).__name__, path=where
                )
            check_types(part, doc["defaults"] if section == "defaults" else schema, section, where)
            cfg = merge(cfg, part)
    for key, extra in ITEM_DEFAULTS.items():
        cfg[key] = [{**extra, **item} for item in cfg[key]]
    if seed is not None:
        cfg["seed"] = seed
    if duration_s is not None:
        cfg["duration_s"] = duration_s
    check_values(cfg, name, path)
    return cfg


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "list"
    if isinstance(value, Mapping):
        return "mapping"
    if value is None:
        return "null"
    return type(value).__name__


def check_types(
    part: Mapping[str, Any], schema: Mapping[str, Any], where: str, path: Path | None
) -> None:
    """Raise :class:`ConfigError` for a key of ``part`` not in ``schema`` or of another type."""
    for key, value in part.items():
        full = f"{where}.{key}"
        if key not in schema:
            raise ConfigError(
                f"unknown key {full}",
                hint=f"known keys there: {', '.join(str(k) for k in schema)}",
                path=path,
            )
        default = schema[key]
        kind, want = _kind(value), _kind(default)
        if key == "schedule" and kind in {"string", "list"}:
            continue  # a preset name or a list, checked with the values
        if want == "null" and kind in {"null", "number"}:
            continue
        if want == "mapping":
            if kind != "mapping":
                raise _type_error(full, value, "a mapping", path)
            check_types(value, default, full, path)
        elif key in ITEM_SCHEMAS:
            if kind != "list":
                raise _type_error(full, value, "a list", path)
            for i, item in enumerate(value):
                if not isinstance(item, Mapping):
                    raise _type_error(f"{full}[{i}]", item, "a mapping", path)
                missing = [
                    k for k in ITEM_SCHEMAS[key] if k not in item and k not in ITEM_DEFAULTS[key]
                ]
                if missing:
                    raise ConfigError(
                        f"{full}[{i}] lacks {', '.join(missing)}",
                        hint=f"give {', '.join(ITEM_SCHEMAS[key])}",
                        path=path,
                    )
                check_types(item, ITEM_SCHEMAS[key], f"{full}[{i}]", path)
        elif want == "list":
            if kind != "list" or not all(_kind(v) == "number" for v in value):
                raise _type_error(full, value, "a list of numbers", path)
            if len(default) == len(AXES) and len(value) != len(AXES):
                raise ConfigError(
                    f"{full} needs {len(AXES)} values, got {len(value)}",
                    value=value,
                    hint=f"give them in axis order {' '.join(AXES)}",
                    path=path,
                )
        elif kind != want:
            raise _type_error(full, value, f"a {want}", path)


def _type_error(key: str, value: Any, want: str, path: Path | None) -> ConfigError:
    return ConfigError(f"{key} must be {want}", value=_short(value), path=path)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_values(cfg: Mapping[str, Any], name: str, path: Path | None) -> None:
    """Range checks on the effective parameters of scenario ``name``."""

    def bad(key: str, value: Any, rule: str, hint: str | None = None) -> ConfigError:
        return ConfigError(
            f"{name}.{key} must be {rule}", value=_short(value), hint=hint, path=path
        )

    def positive(key: str, value: Any) -> None:
        values = value if isinstance(value, list) else [value]
        for v in values:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise bad(key, v, "positive")
            at_most(key, v)

    def non_negative(key: str, value: Any) -> None:
        values = value if isinstance(value, list) else [value]
        for v in values:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise bad(key, v, "zero or positive")
            at_most(key, v)

    def at_most(key: str, v: float) -> None:
        """A time (a key in s) spans at most the longest log; any other value, MAX_VALUE."""
        rate = cfg["rate_hz"]
        timed = key.endswith("_s") and isinstance(rate, (int, float)) and 0 < rate < math.inf
        most = MAX_SAMPLES / float(rate) if timed else MAX_VALUE
        if abs(v) <= most:
            return
        if not timed:
            raise bad(key, v, f"at most {most:g}", hint="is it in SI units (docs/simulate.md)?")
        raise bad(
            key,
            v,
            f"at most {most:g} s at {rate:g} Hz ({MAX_SAMPLES:,} samples, the longest log)",
            hint="simulate a shorter log (--duration S), or several"
            if key == "duration_s"
            else "is it in s (docs/simulate.md)?",
        )

    def whole(key: str, value: Any, low: int) -> None:
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
            raise bad(key, value, f"a whole number >= {low}")

    whole("seed", cfg["seed"], 0)
    whole("start_time_ns", cfg["start_time_ns"], 0)
    if cfg["duration_s"] is not None:
        positive("duration_s", cfg["duration_s"])
    positive("rate_hz", cfg["rate_hz"])
    period = 1e9 / float(cfg["rate_hz"])
    if not 1.0 <= period < 2**63 or abs(period - round(period)) > 1e-3:
        raise bad("rate_hz", cfg["rate_hz"], "a rate whose period is a whole number of ns")
    if cfg["duration_s"] is not None and cfg["duration_s"] < 2 * period * 1e-9:
        raise bad("duration_s", cfg["duration_s"], "at least two samples long")
    if cfg["duration_s"] is not None:
        at_most("duration_s", cfg["duration_s"])  # again, now that rate_hz is known good
    positive("robot.m", cfg["robot"]["m"])
    for key in ("x", "xdot"):
        for v in cfg["initial_error"][key]:
            at_most(f"initial_error.{key}", v)
    non_negative("robot.d_intrinsic", cfg["robot"]["d_intrinsic"])
    for gains in ("gains", "gains_high"):
        if gains in cfg:
            non_negative(f"{gains}.k", cfg[gains]["k"])
            non_negative(f"{gains}.d", cfg[gains]["d"])
    walk = cfg["walk"]
    non_negative("walk.speed_mps", walk["speed_mps"])
    positive("walk.height_m", walk["height_m"])
    positive("walk.gait_frequency_hz", walk["gait_frequency_hz"])
    if walk["gait_frequency_hz"] < cfg["rate_hz"] / MAX_SAMPLES:
        raise bad(
            "walk.gait_frequency_hz",
            walk["gait_frequency_hz"],
            f"at least {cfg['rate_hz'] / MAX_SAMPLES:g} Hz: a stride within the longest log",
        )
    if walk["gait_frequency_hz"] > cfg["rate_hz"] / 2:
        raise bad(
            "walk.gait_frequency_hz",
            walk["gait_frequency_hz"],
            f"at most half of rate_hz ({cfg['rate_hz']:g} Hz): a step lasts two samples or more",
        )
    for key in (
        "sway_m",
        "bounce_m",
        "roll_rad",
        "pitch_rad",
        "yaw_rad",
        "turn_every_s",
        "turn_max_rad",
    ):
        non_negative(f"walk.{key}", walk[key])
    positive("walk.turn_duration_s", walk["turn_duration_s"])
    if 0 < walk["turn_every_s"] < walk["turn_duration_s"]:
        raise bad("walk.turn_every_s", walk["turn_every_s"], "at least walk.turn_duration_s")
    touchdown = cfg["touchdown"]
    non_negative("touchdown.impulse", touchdown["impulse"])
    non_negative("touchdown.duration_s", touchdown["duration_s"])
    for v in touchdown["pattern"]:
        if not 0 <= v <= 1:
            raise bad("touchdown.pattern", v, "between 0 and 1")
    for key, value in cfg["noise"].items():
        if key != "enabled":
            non_negative(f"noise.{key}", value)
    whole("contact_substeps", cfg["contact_substeps"], 1)
    for i, item in enumerate(cfg["step_forces"]):
        _check_axis(f"step_forces[{i}].axis", item["axis"], bad)
        non_negative(f"step_forces[{i}].start_s", item["start_s"])
        positive(f"step_forces[{i}].duration_s", item["duration_s"])
    for i, item in enumerate(cfg["obstacles"]):
        _check_axis(f"obstacles[{i}].axis", item["axis"], bad)
        non_negative(f"obstacles[{i}].start_s", item["start_s"])
        positive(f"obstacles[{i}].stiffness", item["stiffness"])
        if not item["end_s"] > item["start_s"]:
            raise bad(f"obstacles[{i}].end_s", item["end_s"], "after its start_s")
        if item["side"] not in (1, -1, 1.0, -1.0):
            raise bad(f"obstacles[{i}].side", item["side"], "1 or -1")
        non_negative(f"obstacles[{i}].ramp_s", item["ramp_s"])
    checks = {
        "identify": _check_identify,
        "crawl": _check_crawl,
        "bound-change": _check_bounds,
        "push": _check_push,
        "walk-coupled": _check_coupled,
    }
    if name in checks:
        checks[name](cfg, bad, positive, non_negative, whole)


def _check_axis(key: str, value: Any, bad: Any) -> None:
    if value not in AXES:
        raise bad(key, value, f"one of {', '.join(AXES)}")


def _check_identify(
    cfg: Mapping[str, Any], bad: Any, positive: Any, non_negative: Any, whole: Any
) -> None:
    positive("stiffness", cfg["stiffness"])
    if not cfg["stiffness"]:
        raise bad("stiffness", cfg["stiffness"], "a non-empty list")
    for axis, values in cfg["displacements"].items():
        if not values or any(v == 0 for v in values):
            raise bad(f"displacements.{axis}", values, "a non-empty list of non-zero numbers")
    whole("repetitions", cfg["repetitions"], 1)
    positive("ramp_s", cfg["ramp_s"])
    non_negative("hold_s", cfg["hold_s"])
    positive("free_s", cfg["free_s"])
    protocols = ("hold", "step", "push", "damped")
    if cfg["protocol"] not in protocols:
        raise bad("protocol", cfg["protocol"], f"one of {', '.join(protocols)}")
    positive("holding_gains.k", cfg["holding_gains"]["k"])
    positive("holding_gains.d", cfg["holding_gains"]["d"])
    positive("push_s", cfg["push_s"])
    values = cfg["controller_damping"]
    if not isinstance(values, list) or not values:
        raise bad("controller_damping", values, "a non-empty list of numbers")
    non_negative("controller_damping", values)
    trials = cfg["repetitions"] * len(cfg["stiffness"])
    trials *= sum(len(cfg["displacements"].get(axis) or ()) for axis in AXES[:3])
    if trials > MAX_SAMPLES:  # each is one sample or more: listed, they would fill memory
        raise bad("repetitions", cfg["repetitions"], f"at most {MAX_SAMPLES:,} trials in all")
    if cfg["duration_s"] is None:  # the log is as long as its trials: at most the longest
        each = cfg["ramp_s"] + cfg["hold_s"] + cfg["free_s"]
        each += cfg["push_s"] if cfg["protocol"] == "push" else 0.0
        if trials * each * cfg["rate_hz"] > MAX_SAMPLES:
            raise bad(
                "trials",
                f"{trials} of {each:g} s",
                f"at most {MAX_SAMPLES / cfg['rate_hz']:g} s in all ({MAX_SAMPLES:,} samples)",
                hint="give fewer repetitions, stiffness values or displacements, shorter "
                "ramp_s, hold_s or free_s, or a --duration",
            )
    if cfg["protocol"] == "push" and cfg["hold_s"] < 0.15:
        raise bad(
            "hold_s",
            cfg["hold_s"],
            "at least 0.15 s with protocol push (the rest before the push)",
        )


def _check_crawl(
    cfg: Mapping[str, Any], bad: Any, positive: Any, non_negative: Any, whole: Any
) -> None:
    positive("m_crawl", cfg["m_crawl"])
    non_negative("walking_s", cfg["walking_s"])
    non_negative("transition_s", cfg["transition_s"])
    positive("height_crawl_m", cfg["height_crawl_m"])
    non_negative("speed_crawl_mps", cfg["speed_crawl_mps"])


def _check_bounds(
    cfg: Mapping[str, Any], bad: Any, positive: Any, non_negative: Any, whole: Any
) -> None:
    schedule = cfg["schedule"]
    if isinstance(schedule, str):
        if schedule not in {"fig5", "fig7"}:
            raise bad("schedule", schedule, "fig5, fig7 or a list of {t_s, b}")
        return
    if not isinstance(schedule, list) or not schedule:
        raise bad("schedule", schedule, "fig5, fig7 or a non-empty list of {t_s, b}")
    for i, item in enumerate(schedule):
        if not isinstance(item, Mapping) or set(item) != {"t_s", "b"}:
            raise bad(f"schedule[{i}]", item, "a mapping with keys t_s and b")
        non_negative(f"schedule[{i}].t_s", item["t_s"])
        if not isinstance(item["b"], list) or len(item["b"]) != len(AXES):
            raise bad(f"schedule[{i}].b", item["b"], f"{len(AXES)} numbers in axis order")
        positive(f"schedule[{i}].b", item["b"])


def _check_push(
    cfg: Mapping[str, Any], bad: Any, positive: Any, non_negative: Any, whole: Any
) -> None:
    half = float(cfg["duration_s"]) / 2
    for key in ("step_forces", "obstacles"):
        for i, item in enumerate(cfg[key]):
            end = item["end_s"] if key == "obstacles" else item["start_s"] + item["duration_s"]
            if end > half:
                raise bad(
                    f"{key}[{i}]",
                    end,
                    f"over by half of duration_s ({half:g} s)",
                    hint="push repeats its disturbances in each half of duration_s",
                )


def _check_coupled(
    cfg: Mapping[str, Any], bad: Any, positive: Any, non_negative: Any, whole: Any
) -> None:
    body, shift = cfg["body"], cfg["com_shift"]
    positive("body.mass_kg", body["mass_kg"])
    for key, where in (
        ("body.inertia_com", body["inertia_com"]),
        ("body.com_offset_m", body["com_offset_m"]),
        ("com_shift.offset_m", shift["offset_m"]),
    ):
        if len(where) != 3:
            raise bad(key, where, "3 numbers (x y z)")
        if not all(math.isfinite(v) for v in where):
            raise bad(key, where, "finite")
    positive("body.inertia_com", body["inertia_com"])
    positive("gains.k", cfg["gains"]["k"])  # the coupled model needs K and D positive definite
    positive("gains.d", cfg["gains"]["d"])
    non_negative("com_shift.start_s", shift["start_s"])
    non_negative("com_shift.duration_s", shift["duration_s"])
    if cfg["obstacles"]:
        raise bad(
            "obstacles",
            cfg["obstacles"],
            "empty",
            hint="obstacles are simulated per axis; the coupled model takes step_forces",
        )
