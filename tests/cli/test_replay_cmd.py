"""``impplan replay`` and ``impplan report`` as a user runs them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from impplan_cli.api.simulate import simulate
from tests.clirun import run_cli as run

IDENT = Path(__file__).resolve().parents[2] / "sample_logs" / "identify.mcap"

SCHEDULE = {
    "ts": 0.0025,
    "t": [0.0],
    "axes": {
        axis: {"m": [m], "b": [b], "d": [d], "k": [k]}
        for axis, m, b, d, k in [
            ("x", 30, 0.5, 230, 440),
            ("y", 30, 0.5, 230, 440),
            ("z", 30, 0.5, 230, 440),
            ("roll", 0.6, 1.0, 19, 200),
            ("pitch", 1.6, 1.0, 36, 200),
            ("yaw", 1.8, 1.0, 38, 200),
        ]
    },
}


@pytest.fixture
def schedule_file(tmp_path: Path) -> Path:
    """The hand-written SCHEDULE as a file."""
    path = tmp_path / "schedule.json"
    path.write_text(json.dumps(SCHEDULE))
    return path


@pytest.fixture(scope="module")
def push_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("push") / "push.mcap"
    simulate("push", path, duration_s=16.0)
    return path


@pytest.mark.slow
def test_replay_report_and_rerender(
    push_log: Path, schedule_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sched = schedule_file
    report = tmp_path / "report"
    code, out, err = run(
        [
            "replay",
            str(push_log),
            "--schedule",
            str(sched),
            "--compare",
            "low",
            "--compare",
            "high",
            "-o",
            str(report),
        ],
        capsys,
    )
    assert code == 0, err
    assert "replay under the schedule" in out
    names = {p.name for p in report.iterdir()}
    assert {"report.html", "summary.json", "replay_x.png", "replay_yaw.svg"} <= names
    summary = json.loads((report / "summary.json").read_text())
    assert summary["pass"] is True
    assert set(summary["compare"]) == {"low", "high"}
    html = (report / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 6
    assert "http://" not in html
    assert "https://" not in html
    assert "<script" not in html
    # An existing report is not overwritten without --force.
    code, _, err = run(
        ["replay", str(push_log), "--schedule", str(sched), "-o", str(report)], capsys
    )
    assert code == 2
    assert "pass --force" in err
    # `impplan report` re-renders the page from summary.json alone, over it only with --force.
    code, _, err = run(["report", str(report / "summary.json")], capsys)
    assert code == 2
    assert "pass --force" in err
    # nor over a figure it embeds
    png = next(report.glob("replay_*.png"))
    before = png.read_bytes()
    code, _, err = run(["report", str(report / "summary.json"), "-o", str(png), "--force"], capsys)
    assert code == 2
    assert "the report is an HTML page" in err
    assert png.read_bytes() == before
    (report / "report.html").unlink()
    code, out, _ = run(["report", str(report / "summary.json")], capsys)
    assert code == 0
    assert (report / "report.html").read_text() == html
    # A summary that lacks what a replay writes is one line, exit 2; so is an edited one.
    bad = tmp_path / "bad" / "summary.json"
    bad.parent.mkdir()
    for edit in ("window", "samples_only"):
        broken = dict(summary)
        if edit == "window":
            broken.pop("window")
        else:
            broken["axes"] = {"x": summary["axes"]["x"]}
        bad.write_text(json.dumps(broken))
        code, _, err = run(["report", str(bad), "--force"], capsys)
        assert code == 2, err
        assert "not a complete replay summary" in err
        assert len(err.strip().splitlines()) == 1
    # Figures that are not beside the summary are named, on stderr and on the page.
    bad.write_text(json.dumps(summary))
    code, _, err = run(["report", str(bad)], capsys)
    assert code == 0
    assert "not found beside" in err
    assert "replay_x.png" in err
    assert (
        "Not found in the report's folder: replay_x.png" in (bad.parent / "report.html").read_text()
    )
    # The summary's warnings are on the page.
    warned = {**summary, "warnings": ["axis y: reconstruction fit 40 % < 80 %"]}
    bad.write_text(json.dumps(warned))
    code, _, _ = run(["report", str(bad), "--force"], capsys)
    assert code == 0
    page = (bad.parent / "report.html").read_text()
    assert "<h2>Warnings</h2><ul><li>axis y: reconstruction fit 40 % &lt; 80 %</li></ul>" in page


def test_failing_check_exits_1_unless_told_not_to(
    push_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tight = json.loads(json.dumps(SCHEDULE))
    tight["axes"]["y"]["b"] = [0.005]
    sched = tmp_path / "tight.json"
    sched.write_text(json.dumps(tight))
    code, out, err = run(["replay", str(push_log), "--schedule", str(sched), "--json"], capsys)
    assert code == 1
    violations = json.loads(out)["axes"]["y"]["violations"]
    assert violations > 0
    summary = json.loads(out)
    assert summary["verdict"] == "fail"
    assert summary["pass"] is False
    assert summary["axes"]["y"]["verdict"] == "fail"
    assert err.strip() == (
        f"Error: replay fail (y: {summary['axes']['y']['reason']}); "
        "rerun with -o DIR for the report"
    )
    assert summary["axes"]["y"]["reason"].startswith(f"{violations} samples beyond b (|x| ")
    assert "b there 0.005" in summary["axes"]["y"]["reason"]
    for fail_on, exit_code in (("none", 0), ("inconclusive", 0), ("violation", 1), ("both", 1)):
        args = ["replay", str(push_log), "--schedule", str(sched), "--fail-on", fail_on, "--json"]
        code, _, _ = run(args, capsys)
        assert code == exit_code, fail_on


def test_an_inconclusive_replay_exits_as_fail_on_says(
    push_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(json.dumps(SCHEDULE))
    for axis, row in doc["axes"].items():
        row["feasible"] = [axis != "y"]  # the plan could not guarantee y's bound
    sched = tmp_path / "infeasible.json"
    sched.write_text(json.dumps(doc))
    args = ["replay", str(push_log), "--schedule", str(sched), "--json"]
    code, out, err = run(args, capsys)
    assert code == 1
    summary = json.loads(out)
    assert summary["verdict"] == "inconclusive"
    assert summary["reason"] == "the replay cannot vouch for y"
    assert summary["axes"]["y"]["verdict"] == "inconclusive"
    assert "the plan cannot guarantee b on" in summary["axes"]["y"]["reason"]
    assert [a for a, r in summary["axes"].items() if r["verdict"] != "pass"] == ["y"]
    assert err.startswith("Error: replay inconclusive (y: the plan cannot guarantee b on ")
    for fail_on, exit_code in (("none", 0), ("violation", 0), ("inconclusive", 1), ("both", 1)):
        code, _, _ = run([*args, "--fail-on", fail_on], capsys)
        assert code == exit_code, fail_on


def test_min_fit_leaves_axes_whose_residual_is_noise_trusted(
    push_log: Path, schedule_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sched = schedule_file
    args = ["replay", str(push_log), "--schedule", str(sched), "--json"]
    code, out, _ = run(args, capsys)
    assert code == 0
    js = json.loads(out)
    assert js["inputs"]["min_fit_percent"] == 80.0
    assert any(row["reconstruction_fit_percent"] < 80 for row in js["axes"].values())
    # No fit reaches 100 %, but every residual is the log's noise: every axis is trusted.
    code, out, err = run([*args, "--min-fit", "100"], capsys)
    assert code == 0, err
    js = json.loads(out)
    assert js["inputs"]["min_fit_percent"] == 100.0
    for row in js["axes"].values():
        assert row["residual_to_noise"] <= js["inputs"]["noise_ratio_max"]
        assert row["fit_ok"] is True
        assert "the rest is noise" in row["reason"]
    code, _, err = run([*args, "--min-fit", "101"], capsys)
    assert code == 2


@pytest.mark.parametrize(
    ("extra", "schedule", "message"),
    [
        ([], {"ts": 0.0025, "t": [0.0, 0.0025], "axes": {}}, "axes"),
        (["--compare", "medium"], SCHEDULE, "12 finite numbers >= 0"),
        (["--contact", "z,0,100"], SCHEDULE, "non-zero position"),
        (["--window", "4"], SCHEDULE, "--window must be odd"),
    ],
)
def test_bad_input_exit_2(
    push_log: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    schedule: dict[str, object],
    message: str,
) -> None:
    sched = tmp_path / "s.json"
    sched.write_text(json.dumps(schedule))
    code, _, err = run(["replay", str(push_log), "--schedule", str(sched), *extra], capsys)
    assert code == 2
    assert message in err
    assert err.count("\n") == 1


def test_every_schedule_format_plan_writes_replays_alike(
    push_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(["identify", str(IDENT), "-o", str(tmp_path / "i.json")], capsys)
    assert code == 0, err
    plan = ["plan", "--inertia-log", str(push_log), "--x0-max", "0.02,0.02,0.01,0.02,0.01,0.01"]
    plan += ["--xdot0-max", "0.2,0.15,0.08,0.4,0.15,0.15", "--b", "0.04,0.04,0.04,0.52,0.52,0.52"]
    plan += ["--identified", str(tmp_path / "i.json")]
    summaries = []
    for name in ("plan.json", "plan.csv", "plan.npz", "plan.mcap"):
        code, _, err = run([*plan, "-o", str(tmp_path / name)], capsys)
        assert code == 0, err
        args = ["replay", str(push_log), "--schedule", str(tmp_path / name), "--json"]
        code, out, err = run([*args, "--fail-on", "none"], capsys)
        assert code == 0, err
        summary = json.loads(out)
        assert summary["inputs"].pop("schedule").endswith(name)
        summary["inputs"].pop("schedule_sha256")
        summaries.append(summary)
    assert summaries[0]["inputs"]["d_intrinsic"] != [0.0] * 6
    for other in summaries[1:]:
        assert other == summaries[0]


def test_the_measured_peak_is_the_errors_commands(
    push_log: Path, schedule_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sched = schedule_file
    code, out, err = run(["replay", str(push_log), "--schedule", str(sched), "--json"], capsys)
    assert code == 0, err
    axes = json.loads(out)["axes"]
    code, out, _ = run(["errors", str(push_log), "--json"], capsys)
    assert code == 0
    x0_max = json.loads(out)["x0_max"]
    for axis, row in axes.items():
        assert row["measured_max_abs_error"] == x0_max[axis]


def test_what_the_schedule_does_not_guarantee_is_warned_about(
    push_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(json.dumps(SCHEDULE))
    for axis, row in doc["axes"].items():
        row["feasible"] = [axis != "y"]
    doc["inputs"] = {
        "x0_max": {a: 1e-9 if a == "z" else 1.0 for a in ("x", "y", "z", "roll", "pitch", "yaw")},
        "xdot0_max": dict.fromkeys(("x", "y", "z", "roll", "pitch", "yaw"), 10.0),
    }
    doc["inputs"]["x0_max"]["yaw"] = None  # no number: no limit (a hand-edited file)
    sched = tmp_path / "schedule.json"
    sched.write_text(json.dumps(doc))
    args = ["replay", str(push_log), "--schedule", str(sched), "--json", "--fail-on", "violation"]
    code, out, err = run(args, capsys)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["inputs"]["schedule_infeasible"]["y"] == summary["samples"]
    warnings = [w for w in summary["warnings"] if "fit" not in w]
    assert warnings == [
        f"the schedule cannot guarantee b for {summary['samples']} samples on y of this window "
        "(the plan marked them infeasible: b <= x0_max, or no d within the limits)",
        "the replay starts at t = 0.000 s from errors above the schedule's x0_max or xdot0_max "
        "on z: its bound b is guaranteed only from initial errors within them (start the window "
        "elsewhere)",
    ]
    sched.write_text(json.dumps(SCHEDULE))  # a hand-written schedule says nothing of either
    code, out, _ = run(["replay", str(push_log), "--schedule", str(sched), "--json"], capsys)
    assert [w for w in json.loads(out)["warnings"] if "fit" not in w] == []


@pytest.mark.parametrize("columns", [80, 120])
def test_the_tables_fit_the_terminal_without_losing_a_number(
    push_log: Path,
    schedule_file: Path,
    columns: int,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["replay", str(push_log), "--schedule", str(schedule_file), "--compare", "low"]
    args += ["--compare", "high"]
    code, out, _ = run([*args, "--json"], capsys)
    summary = json.loads(out)
    monkeypatch.setenv("COLUMNS", str(columns))
    code, out, _ = run(args, capsys)
    assert code == 0
    assert max(len(line) for line in out.splitlines()) <= columns
    assert "…" not in out
    for axis, row in summary["axes"].items():
        for key in ("max_abs_error", "abs_error_at_worst", "b_at_worst", "worst_margin"):
            assert f" {row[key]:.4g} " in out, (axis, key)
        assert f" {row['t_worst']:.3f} " in out
        assert f" {row['peak_force']:.4g} " in out
        assert f" {row['rms_force']:.4g} " in out
        assert f"{axis}: {row['verdict']}: " in out
        for name in ("low", "high"):
            run_row = summary["compare"][name]["axes"][axis]
            assert f" {run_row['max_abs_error']:.4g} " in out
            assert f" {run_row['peak_force']:.4g} " in out
    assert "low viol." in out.replace("\n", " ") or "low viol" in out
    assert f"verdict: {summary['verdict']}: {summary['reason']}" in out
