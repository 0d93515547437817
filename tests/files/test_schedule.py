"""Schedules written as JSON, CSV, MCAP and ROS 2 parameters, and read back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from impplan_cli.core.planning.planner import plan_schedule
from impplan_cli.core.planning.schedule import Schedule
from impplan_cli.errors import ConfigError, InputError, OutputExistsError
from impplan_cli.files.schedule_read import read_schedule
from impplan_cli.files.schedule_write import write_ros_params, write_schedule
from impplan_cli.logs.formats import LogFormat
from impplan_cli.logs.reader import open_log

X0 = np.array([0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301])
XDOT0 = np.array([0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633])
B = np.array([0.04] * 3 + [math.pi / 6] * 3)
M = np.array([30.0, 30.0, 30.0, 1.2, 2.5, 2.8])
FIELDS = ("m", "b", "d", "k", "d_total", "mdot", "limit", "feasible", "peak")


def planned(n: int = 1500, *, d_intrinsic: bool = True) -> Schedule:
    t = np.arange(n) * 0.0025
    m = M * (1 + 0.2 * np.sin(2 * np.pi * t[:, None] / 1.5))
    b = np.tile(B, (n, 1))
    b[n // 3 : n // 2, :3] *= 0.5
    b[n // 3 : n // 2, 0] = 0.01  # below x0_max: infeasible samples, infinite-free peaks
    return plan_schedule(
        m,
        b,
        x0_max=X0,
        xdot0_max=XDOT0,
        ts=0.0025,
        t=t + 2.0,
        d_intrinsic=[50.0, 60.0, 70.0, 0.0, 0.0, 0.0] if d_intrinsic else None,
        inputs={"t0_ns": 1_700_000_000_000_000_000, "limits": {"u_k": [math.inf] * 6}},
    )


@pytest.mark.parametrize("suffix", ["json", "csv", "npz"])
def test_round_trip(tmp_path: Path, suffix: str) -> None:
    sched = planned()
    path = write_schedule(sched, tmp_path / f"plan.{suffix}")
    back = read_schedule(path)
    assert back.ts == sched.ts
    np.testing.assert_array_equal(back.t, sched.t)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(sched, name), err_msg=name)
    assert back.constraint == "exact"
    np.testing.assert_array_equal(back.d_intrinsic, sched.d_intrinsic)  # type: ignore[arg-type]
    assert not back.feasible.all()  # type: ignore[union-attr]
    # What it was planned from survives every format (inf as null, as JSON has it).
    assert back.inputs["t0_ns"] == 1_700_000_000_000_000_000
    assert back.inputs["limits"] == {"u_k": [None] * 6}
    with pytest.raises(OutputExistsError):
        write_schedule(sched, path)
    write_schedule(sched, path, force=True)


def test_json_layout_and_constant_series(tmp_path: Path) -> None:
    sched = planned(d_intrinsic=False)
    path = write_schedule(sched, tmp_path / "plan.json")
    doc = json.loads(path.read_text())
    assert doc["ts"] == 0.0025
    assert len(doc["t"]) == len(sched)
    x = doc["axes"]["x"]
    assert set(x) == {"m", "b", "d", "k", "mdot", "limit", "feasible", "peak"}
    assert len(x["m"]) == len(sched)
    assert doc["axes"]["roll"]["b"] == [pytest.approx(math.pi / 6)]  # constant: one element
    assert doc["inputs"]["limits"]["u_k"][0] is None  # inf is not JSON
    assert "d_total" not in x


def test_hand_written_json_schedule(tmp_path: Path) -> None:
    axes = {
        axis: {"m": [30.0], "b": [0.04], "d": [230.0, 200.0, 180.0], "k": [440.0]}
        for axis in ("x", "y", "z", "roll", "pitch", "yaw")
    }
    path = tmp_path / "hand.json"
    path.write_text(json.dumps({"ts": 0.01, "t": [0.0, 1.0, 2.5], "axes": axes}))
    sched = read_schedule(path)
    assert sched.m.shape == (3, 6)
    np.testing.assert_array_equal(sched.k[:, 0], [440.0] * 3)
    d, _ = sched.gains_at(np.array([0.5, 1.0, 9.0]))
    np.testing.assert_array_equal(d[:, 0], [230.0, 200.0, 180.0])
    assert sched.limit is None
    assert sched.constraint is None
    assert not sched.is_constant()


def test_hand_written_csv_schedule(tmp_path: Path) -> None:
    header = ",".join(
        ["t"] + [f"{f}_{a}" for f in "mbdk" for a in ("x", "y", "z", "roll", "pitch", "yaw")]
    )
    rows = ["0.0," + ",".join(["30"] * 6 + ["0.04"] * 6 + ["230"] * 6 + ["440"] * 6)]
    rows.append("0.0025," + ",".join(["30"] * 6 + ["0.04"] * 6 + ["240"] * 6 + ["480"] * 6))
    path = tmp_path / "hand.csv"
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    sched = read_schedule(path)
    assert sched.ts == 0.0025  # from the spacing of t
    np.testing.assert_array_equal(sched.d[:, 3], [230.0, 240.0])
    path.write_text(header + "\n" + rows[0] + "\n")
    with pytest.raises(ConfigError, match="gives no ts"):
        read_schedule(path)
    path.write_text("# ts: 0.01\n" + header + "\n" + rows[0] + "\n")
    assert read_schedule(path).ts == 0.01


def hand(**changes: object) -> dict[str, object]:
    axes = {
        axis: {"m": [30.0], "b": [0.04], "d": [230.0], "k": [440.0]}
        for axis in ("x", "y", "z", "roll", "pitch", "yaw")
    }
    doc: dict[str, object] = {"ts": 0.0025, "t": [0.0, 0.0025], "axes": axes}
    doc.update(changes)
    return doc


def _axes(**x: object) -> dict[str, object]:
    axes = hand()["axes"]
    assert isinstance(axes, dict)
    axes["x"] = {"m": [30.0], "b": [0.04], "d": [230.0], "k": [440.0], **x}
    return axes


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (hand(ts=0), "ts must be > 0"),
        (hand(ts=-0.1), "ts must be > 0"),
        (hand(t=[0.0, 0.0]), "strictly increasing"),
        (hand(extra=1), "unknown key in the schedule"),
        (hand(axes=_axes(m=[0.0])), "m must be > 0"),
        (hand(axes=_axes(b=[-0.04])), "b must be > 0"),
        (hand(axes=_axes(d=[1.0, 2.0, 3.0])), "has 3 values for 2 times"),
        (hand(axes=_axes(q=[1.0])), "unknown series in axis x"),
        (hand(axes=_axes(limit=["tight"])), "unknown limit"),
        (
            hand(axes=_axes(d=[[1.0, 2.0]])),
            r"d of axis x must be a list of numbers \(shape \(1, 2\)\)",
        ),
        (hand(axes=_axes(d=[[1.0], [2.0, 3.0]])), "d of axis x must be numbers"),
        (hand(axes=_axes(feasible=["yes"])), "feasible of axis x must be true or false"),
        ({"ts": 0.0025, "axes": {}}, "no 't'"),
        (hand(axes={"x": {}}), "axes must be"),
        (hand(inputs=[1, 2]), "the schedule's inputs must be a JSON object"),
        (hand(d_intrinsic=[0, 0, -5, 0, 0, 0]), r"d_intrinsic on z must be >= 0 \(-5\)"),
    ],
)
def test_bad_schedules(tmp_path: Path, doc: dict[str, object], message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=message):
        read_schedule(path)


def test_a_csv_inputs_line_that_is_not_an_object(tmp_path: Path) -> None:
    path = write_schedule(planned(), tmp_path / "plan.csv")
    text = path.read_text()
    start = text.index("# inputs: ")
    end = text.index("\n", start)
    path.write_text(text[:start] + "# inputs: [1, 2" + text[end:])
    with pytest.raises(ConfigError, match="'# inputs:' line is not valid JSON"):
        read_schedule(path)
    path.write_text(text[:start] + "# inputs: [1, 2]" + text[end:])
    with pytest.raises(ConfigError, match="the schedule's inputs must be a JSON object"):
        read_schedule(path)


def test_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown schedule format"):
        write_schedule(planned(10), tmp_path / "plan.txt")
    with pytest.raises(ConfigError, match=r"read from \.json, \.csv, \.npz or \.mcap"):
        read_schedule(tmp_path / "plan.bag")


def test_mcap_gains_and_bounds(tmp_path: Path) -> None:
    sched = planned(600)
    path = write_schedule(sched, tmp_path / "plan.mcap")
    with open_log(path) as log:
        assert log.topics["/impedance/gains"].msgtype == "std_msgs/msg/Float64MultiArray"
        gains = list(log.messages(["/impedance/gains"]))
        bounds = list(log.messages(["/impedance/bounds"]))
        assert len(gains) == len(sched)
        for i in (0, 250, 599):
            values = np.asarray(log.decode("/impedance/gains", gains[i].data).data)
            np.testing.assert_array_equal(values, np.concatenate([sched.k[i], sched.d[i]]))
            assert gains[i].t_ns == 1_700_000_000_000_000_000 + round(sched.t[i] * 1e9)
        assert 2 < len(bounds) < 10  # first, last and both sides of each change
        stamps = {m.t_ns: np.asarray(log.decode("/impedance/bounds", m.data).data) for m in bounds}
        for t_ns, b in stamps.items():
            i = int(np.flatnonzero(gains_t(gains) == t_ns)[0])
            np.testing.assert_array_equal(b, sched.b[i])
        assert "impplan_schedule" in log.metadata


def gains_t(gains: list[object]) -> np.ndarray:
    return np.array([g.t_ns for g in gains])  # type: ignore[attr-defined]


def test_ros_params_for_constant_gains(tmp_path: Path) -> None:
    sched = plan_schedule(M, B, x0_max=X0, xdot0_max=XDOT0, ts=0.0025)
    path = write_ros_params(sched, tmp_path / "gains.yaml")
    doc = yaml.safe_load(path.read_text())
    params = doc["/**"]["ros__parameters"]["impedance"]
    assert params["damping"] == pytest.approx(list(sched.d[0]))
    assert params["stiffness"] == pytest.approx(list(sched.k[0]))
    assert path.read_text().startswith("# Impedance gains planned by impplan")
    with pytest.raises(ConfigError, match="needs constant gains"):
        write_ros_params(planned(50), tmp_path / "varying.yaml")


def test_npz_same_schedule_as_json_and_constant_series_as_one_row(tmp_path: Path) -> None:
    sched = planned()
    from_json = read_schedule(write_schedule(sched, tmp_path / "plan.json"))
    path = write_schedule(sched, tmp_path / "plan.npz")
    from_npz = read_schedule(path)
    for name in ("t", *FIELDS):
        np.testing.assert_array_equal(getattr(from_npz, name), getattr(from_json, name), name)
    assert from_npz.inputs == from_json.inputs
    assert from_npz.zeta == from_json.zeta
    with np.load(path, allow_pickle=False) as z:
        assert z["m"].shape == (len(sched), 6)
        assert z["limit"].dtype == np.int8
        meta = json.loads(str(z["meta"][()]))
    assert meta["format"] == "impplan-schedule/1"
    constant = planned(50)
    constant_m = Schedule(**{**constant.__dict__, "m": np.broadcast_to(M, (50, 6))})
    path = write_schedule(constant_m, tmp_path / "constant.npz")
    with np.load(path, allow_pickle=False) as z:
        assert z["m"].shape == (1, 6)
    back = read_schedule(path)
    assert back.m.shape == (50, 6)
    assert back.m.strides[0] == 0  # one row, broadcast: no copy per sample


def _npz(path: Path, **change: object) -> Path:
    sched = planned(40)
    write_schedule(sched, path)
    with np.load(path, allow_pickle=False) as z:
        arrays = {name: z[name] for name in z.files}
    for name, value in change.items():
        if value is None:
            arrays.pop(name)
        else:
            arrays[name] = value  # type: ignore[assignment]
    with open(path, "wb") as f:
        np.savez(f, **arrays)  # type: ignore[arg-type]
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"d": None}, "has no 'd'"),
        ({"meta": None}, "has no 'meta'"),
        ({"extra": np.zeros(3)}, "unknown array"),
        ({"m": np.ones((7, 6))}, r"m must be \(40, 6\) or \(1, 6\)"),
        ({"m": np.ones((40, 5))}, r"m must be"),
        ({"k": np.ones((40, 6), dtype=np.int64)}, "k has the wrong type"),
        ({"m": -np.ones((40, 6))}, "m must be > 0"),
        ({"limit": np.full((1, 6), 99, np.int8)}, "unknown limit code"),
        ({"t": np.zeros(40)}, "strictly increasing"),
        ({"meta": np.array("[1, 2]")}, "'meta' must be a JSON object"),
        ({"meta": np.array(json.dumps({"axes": ["a"]}))}, "axes must be"),
        ({"meta": np.array(json.dumps({"constraint": "exact"}))}, "no 'ts'"),
    ],
)
def test_bad_npz_schedules(tmp_path: Path, change: dict[str, object], message: str) -> None:
    path = _npz(tmp_path / "plan.npz", **change)
    with pytest.raises(ConfigError, match=message):
        read_schedule(path)


def test_npz_that_is_not_one(tmp_path: Path) -> None:
    path = tmp_path / "plan.npz"
    with pytest.raises(InputError, match="no such file"):
        read_schedule(path)
    path.write_bytes(b"not a zip file")
    with pytest.raises(ConfigError, match=r"not a schedule \.npz \(not a zip archive\)"):
        read_schedule(path)
    pickled = tmp_path / "pickled.npz"
    with open(pickled, "wb") as f:
        np.savez(f, t=np.arange(3.0), meta=np.array([{"ts": 1.0}], dtype=object))
    with pytest.raises(ConfigError, match=r"not a schedule \.npz"):
        read_schedule(pickled)


def test_large_npz_series_are_mapped_from_the_file(tmp_path: Path) -> None:
    sched = planned(25_000)  # (25000, 6) doubles: 1.2 MB per series
    path = write_schedule(sched, tmp_path / "long.npz")
    back = read_schedule(path)
    for name in ("t", *FIELDS):
        np.testing.assert_array_equal(getattr(back, name), getattr(sched, name), name)
    assert isinstance(back.m, np.memmap) or isinstance(back.m.base, np.memmap)
    assert not back.m.flags.writeable  # the input is never modified
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ConfigError, match=r"not a schedule \.npz"):
        read_schedule(truncated)


def test_mcap_reads_back_what_was_written(tmp_path: Path) -> None:
    import dataclasses

    sched = planned(600)
    sched = dataclasses.replace(sched, d_intrinsic=np.arange(6.0), inputs={"t0_ns": 5, "a": [1]})
    back = read_schedule(write_schedule(sched, tmp_path / "plan.mcap"))
    for name in ("t", "m", "b", "d", "k", "d_total", "mdot", "limit", "feasible", "peak"):
        ours, theirs = getattr(sched, name), getattr(back, name)
        assert (ours is None) == (theirs is None), name
        if ours is not None:
            np.testing.assert_array_equal(theirs, ours, err_msg=name)
            assert theirs.dtype == np.asarray(ours).dtype, name
    assert (back.ts, back.zeta, back.constraint) == (sched.ts, sched.zeta, sched.constraint)
    np.testing.assert_array_equal(back.d_intrinsic, sched.d_intrinsic)
    assert back.inputs == sched.inputs


def test_an_mcap_that_is_no_schedule_is_one_error(tmp_path: Path) -> None:
    from impplan_cli.logs.writers import LogWriter

    other = tmp_path / "log.mcap"
    with LogWriter(other, LogFormat.MCAP) as log:
        handle = log.add_topic("/impedance/gains", "std_msgs/msg/Float64MultiArray")
        log.write(handle, 1, log.float64_array(np.zeros(12)))
    with pytest.raises(ConfigError, match="not a schedule MCAP"):
        read_schedule(other)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(write_schedule(planned(50), tmp_path / "p.mcap").read_bytes()[:300])
    with pytest.raises(ConfigError):
        read_schedule(cut)


def test_a_one_sample_schedule_of_the_wrong_shape_names_the_one_shape(tmp_path: Path) -> None:
    path = write_schedule(planned(), tmp_path / "plan.npz")
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    n = len(arrays["t"])
    one = {k: (v[:1] if v.ndim and v.shape[0] == n else v) for k, v in arrays.items()}
    one["d"] = arrays["d"][:2]
    bad = tmp_path / "one.npz"
    np.savez(bad, **one)
    with pytest.raises(ConfigError, match=r"d must be \(1, 6\) \(shape \(2, 6\)\)"):
        read_schedule(bad)
