"""The ``--trials`` table: CSV and YAML, checks, and times against the logs."""

from __future__ import annotations

from pathlib import Path

import pytest

from impplan_cli.errors import ConfigError
from impplan_cli.files.trials_table import TableRow, read_trials_table, rows_for_logs


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_csv(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "t.csv",
        "# trials of the x axis\nAxis, start, end, k, x0\nx,1.0,3.5,800,0.02\ny,4,6.5,1000,\n",
    )
    rows = read_trials_table(path)
    assert rows == [
        TableRow("x", 1.0, 3.5, 800.0, 0.02, "1", None, 1),
        TableRow("y", 4.0, 6.5, 1000.0, None, "2", None, 2),
    ]


@pytest.mark.parametrize("wrapped", [False, True])
def test_yaml(tmp_path: Path, wrapped: bool) -> None:
    body = "- {axis: roll, start: 0.5, end: 2.0, k: 300, trial: r1, log: b.mcap}\n"
    text = "trials:\n  " + body if wrapped else body
    rows = read_trials_table(write(tmp_path, "t.yaml", text))
    assert rows == [TableRow("roll", 0.5, 2.0, 300.0, None, "r1", "b.mcap", 1)]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("axis,start,end\nx,1,2\n", "lacks columns"),
        ("axis,start,end,k\nq,1,2,800\n", "unknown axis"),
        ("axis,start,end,k\nx,one,2,800\n", "start must be a number"),
        ("axis,start,end,k\nx,3,2,800\n", "end must be after start"),
        ("axis,start,end,k\nx,1,2,-5\n", "k must be positive"),
        ("axis,start,end,k\nx,1,inf,800\n", "end must be finite"),
        ("axis,start,end,k\n", "no rows"),
    ],
)
def test_bad_csv(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        read_trials_table(write(tmp_path, "t.csv", text))


def test_bad_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not valid YAML"):
        read_trials_table(write(tmp_path, "t.yaml", "- [unclosed\n"))
    with pytest.raises(ConfigError, match="list of mappings"):
        read_trials_table(write(tmp_path, "u.yml", "axis: x\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        read_trials_table(tmp_path / "missing.csv")


def rows(*specs: tuple[float, float, str | None]) -> list[TableRow]:
    return [TableRow("x", a, b, 800.0, None, str(i), log, i) for i, (a, b, log) in enumerate(specs)]


def test_rows_for_logs() -> None:
    logs = ["/data/a.mcap", "/data/run_b"]
    table = rows((0.0, 1.0, "a.mcap"), (1.0, 2.0, "run_b"), (2.0, 3.0, "1"), (0.5, 1.0, "a"))
    per_log = rows_for_logs(table, logs=logs, durations=[5.0, 5.0], path="t.csv")
    assert [r.line for r in per_log[0]] == [0, 3]
    assert [r.line for r in per_log[1]] == [1, 2]
    single = rows_for_logs(rows((0.0, 5.0, None)), logs=["a.mcap"], durations=[5.0], path="t")
    assert len(single[0]) == 1


def test_rows_outside_the_log() -> None:
    with pytest.raises(ConfigError, match=r"outside the log a\.mcap \(0 \.\. 5\.000 s\)"):
        rows_for_logs(rows((4.0, 6.0, None)), logs=["a.mcap"], durations=[5.0], path="t.csv")
    with pytest.raises(ConfigError, match="outside the log"):
        rows_for_logs(rows((-1.0, 2.0, None)), logs=["a.mcap"], durations=[5.0], path="t.csv")


def test_rows_need_a_log_with_several_logs() -> None:
    with pytest.raises(ConfigError, match="no log column but there are 2 logs"):
        rows_for_logs(rows((0.0, 1.0, None)), logs=["a", "b"], durations=[5, 5], path="t")
    with pytest.raises(ConfigError, match="names a log that was not given"):
        rows_for_logs(rows((0.0, 1.0, "c")), logs=["a", "b"], durations=[5, 5], path="t")


def test_the_simulators_truth_is_a_trials_table(tmp_path: Path) -> None:
    """`impplan simulate identify --truth-json` writes its trials as start_s/end_s in JSON."""
    from impplan_cli.api.simulate import simulate

    truth = tmp_path / "truth.json"
    simulate("identify", tmp_path / "id.mcap", duration_s=10.0, truth_json=truth)
    rows = read_trials_table(truth)
    import json

    expected = json.loads(truth.read_text())["trials"]
    assert [(r.axis, r.start_s, r.end_s, r.k) for r in rows] == [
        (t["axis"], t["start_s"], t["end_s"], t["k"]) for t in expected
    ]
