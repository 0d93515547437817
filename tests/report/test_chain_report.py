"""``impplan report`` of the whole chain, from the commands' real outputs (conftest.py)."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.naming import AXES
from tests.clirun import run_cli as run


def _section(page: str, anchor: str) -> str:
    """The page from the ``<h2 id=anchor>`` heading to the next ``<h2``."""
    start = page.index(f"<h2 id='{anchor}'>")
    end = page.find("<h2", start + 1)
    return page[start : end if end > 0 else None]


def _rows(part: str) -> list[list[str]]:
    """Every table row of ``part`` as its cells' text."""
    rows = []
    for row in re.findall(r"<tr[^>]*>(.*?)</tr>", part, flags=re.S):
        cells = re.findall(r"<t[hd]>(.*?)</t[hd]>", row, flags=re.S)
        rows.append([html.unescape(re.sub(r"<[^>]+>", "", c)).strip() for c in cells])
    return rows


def _row(rows: list[list[str]], first: str) -> list[str]:
    return next(r for r in rows if r and r[0] == first)


def _g(value: float) -> str:
    return f"{value:.4g}"


def test_errors_section_gives_the_maxima_and_where(chain: dict[str, Path]) -> None:
    page = chain["report"].read_text()
    errors = json.loads(chain["errors"].read_text())
    rows = _rows(_section(page, "errors"))
    assert rows[0] == ["axis", "x0_max", "at t (s)", "xdot0_max", "at t (s)"]
    for axis in AXES:
        row = _row(rows, axis)
        assert row[1].split()[0] == _g(errors["x0_max"][axis])
        assert row[2] == _g(errors["t_peak"]["x0_max"][axis])
        assert row[3].split()[0] == _g(errors["xdot0_max"][axis])
        assert row[4] == _g(errors["t_peak"]["xdot0_max"][axis])
    assert errors["log"] in _section(page, "errors")


def test_identification_section_gives_values_intervals_and_fits(chain: dict[str, Path]) -> None:
    page = chain["report"].read_text()
    ident = json.loads(chain["identified"].read_text())
    rows = _rows(_section(page, "identification"))
    assert set(ident["axes"]) == {"x", "y", "z"}
    for axis, r in ident["axes"].items():
        row = _row(rows, axis)
        lo, hi = r["d_intrinsic_ci95"]
        assert row[1] == _g(r["m"])
        assert row[3] == _g(r["d_intrinsic"])
        assert row[4] == f"[{_g(lo)}, {_g(hi)}]"
        assert row[5] == _g(r["fit_percent"])
        assert row[7] == str(r["trials_used"])
        assert row[9] == f"hold {r['protocols']['hold']}"
    source = ident["source"][0]
    assert _row(rows, source["log"])[3] == str(source["trials_accepted"])


def test_plan_section_gives_the_time_varying_ranges(chain: dict[str, Path]) -> None:
    page = chain["report"].read_text()
    schedule = json.loads(chain["schedule"].read_text())
    plan = _section(page, "plan")
    assert "schedule.json</code>: time-varying gains</h3>" in plan
    assert plan.count("<img ") == 1
    assert "src='data:image/png;base64," in plan
    rows = _rows(plan)
    for axis in AXES:
        row = _row(rows, axis)
        series = schedule["axes"][axis]
        for col, key in ((2, "b"), (3, "d"), (5, "k")):
            values = np.array(series[key], dtype=float)
            lo, hi = _g(values.min()), _g(values.max())
            assert row[col] == (lo if lo == hi else f"{lo} - {hi}"), (axis, key)
        bad = int(np.count_nonzero(~np.array(series["feasible"], dtype=bool)))
        assert row[7] == "-" if not bad else row[7].startswith(f"{bad} samples: ")
    # The bounds tightened at 4 s and reset at 8 s, as the log's events say.
    b_x = np.array(schedule["axes"]["x"]["b"], dtype=float)
    assert len(np.unique(b_x)) == 2
    assert "from 4 s:" in plan
    assert "from 8 s:" in plan


def test_replays_section_gives_each_verdict_and_reason(chain: dict[str, Path]) -> None:
    page = chain["report"].read_text()
    replays = _section(page, "replays")
    for name in ("replay_bounds", "replay_walk"):
        summary = json.loads((chain[name] / "summary.json").read_text())
        start = replays.index(f"<code>{html.escape(summary['inputs']['log'])}</code>: ")
        part = replays[start:]
        part = part[: part.find("<h3", 1) if part.find("<h3", 1) > 0 else None]
        assert f"<span class='v-{summary['verdict']}'>" in part[:300]
        rows = _rows(part)
        for axis in AXES:
            assert _row(rows, axis)[1:3] == [
                summary["axes"][axis]["verdict"],
                summary["axes"][axis]["reason"],
            ]
        assert part.count("<img ") == 6  # the main figure, and the other five folded
    verdicts = [
        json.loads((chain[n] / "summary.json").read_text())["verdict"]
        for n in ("replay_bounds", "replay_walk")
    ]
    worst = (
        "fail" if "fail" in verdicts else "inconclusive" if "inconclusive" in verdicts else "pass"
    )
    assert f"replays: <span class='v-{worst}'>{worst}</span>" in page


def test_the_page_is_self_contained(chain: dict[str, Path]) -> None:
    page = chain["report"].read_text()
    links = re.findall(r"""(?:src|href)\s*=\s*['"]([^'"]*)""", page)
    assert links
    outside = [link[:40] for link in links if not link.startswith(("data:", "#"))]
    assert outside == []
    assert not re.search(r"(?i)url\(|https?:|file:", re.sub(r"data:[^'\"]*", "", page))


@pytest.mark.parametrize(
    ("option", "given", "said"),
    [
        ("--errors", "identified", "this is the result of `impplan identify"),
        ("--identified", "errors", "this is the errors of `impplan errors"),
        ("--schedule", "errors", "give it to --errors"),
        ("--replay", "schedule", "this is a schedule"),
        ("--errors", "replay_walk", "give it to --replay"),
    ],
)
def test_a_file_of_another_kind_is_refused_in_one_line(
    chain: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    option: str,
    given: str,
    said: str,
) -> None:
    path = chain[given] / "summary.json" if given.startswith("replay") else chain[given]
    out = tmp_path / "r.html"
    code, _, err = run(["report", option, str(path), "-o", str(out)], capsys)
    assert code == 2
    assert err.count("\n") == 1, err
    assert str(path) in err
    assert said in err, err
    assert not out.exists()


def test_unknown_json_and_nothing_given_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "other.json"
    other.write_text('{"a": 1}')
    code, _, err = run(["report", "--errors", str(other), "-o", str(tmp_path / "r.html")], capsys)
    assert code == 2
    assert "no impplan output has its keys" in err
    assert err.count("\n") == 1
    code, _, err = run(["report"], capsys)
    assert code == 2
    assert "nothing to report" in err
    code, _, err = run(["report", "--errors", str(other)], capsys)
    assert code == 2
    assert "needs -o" in err


def test_some_parts_only_and_no_overwrite_without_force(
    chain: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plan.html"
    code, stdout, _ = run(["report", "--schedule", str(chain["schedule"]), "-o", str(out)], capsys)
    assert code == 0
    assert stdout.strip() == f"report: {out}"
    page = out.read_text()
    assert "<h2 id='plan'>" in page
    assert "<h2 id='errors'>" not in page
    assert "<h2 id='replays'>" not in page
    # An existing report stays as it is without --force, and after a failed run.
    code, _, err = run(["report", "--errors", str(chain["errors"]), "-o", str(out)], capsys)
    assert code == 2
    assert "output exists" in err
    assert out.read_text() == page
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"x0_max": [1, 2, 3], "xdot0_max": [0] * 6}))
    code, _, err = run(["report", "--errors", str(bad), "-o", str(out), "--force"], capsys)
    assert code == 2
    assert "x0_max needs 6 values" in err
    assert out.read_text() == page
    code, _, _ = run(
        ["report", "--errors", str(chain["errors"]), "-o", str(out), "--force"], capsys
    )
    assert code == 0
    assert "<h2 id='errors'>" in out.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json", "plan.html"]  # no temp left


def test_a_summary_given_as_argument_joins_the_chain(
    chain: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.html"
    summary = chain["replay_walk"] / "summary.json"
    args = ["report", str(summary), "--errors", str(chain["errors"]), "-o", str(out)]
    code, _, _ = run(args, capsys)
    assert code == 0
    page = out.read_text()
    assert "<h2 id='errors'>" in page
    assert "1 replays:" in page


def test_a_hand_written_schedule_without_inputs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.cli.test_replay_cmd import SCHEDULE

    path = tmp_path / "gains.json"
    path.write_text(json.dumps(SCHEDULE))
    out = tmp_path / "r.html"
    code, _, err = run(["report", "--schedule", str(path), "-o", str(out)], capsys)
    assert code == 0, err
    plan = _section(out.read_text(), "plan")
    assert "gains.json</code>: constant gains</h3>" in plan
    assert "hand-written constraint" in plan
    row = _row(_rows(plan), "roll")
    assert row[1:4] == ["0.6", "1", "19"]
    assert row[4] == "-"  # no d_total: the schedule has no intrinsic damping
    assert row[7] == "-"
