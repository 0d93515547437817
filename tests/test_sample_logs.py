"""The shipped sample_logs/ are exactly what the simulator writes, small, and in every format."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from impplan_cli.api.sample_logs import SAMPLES, compare_logs, verify_samples
from impplan_cli.api.simulate import simulate
from impplan_cli.logs.formats import LogFormat, detect_format
from impplan_cli.signals.load import load_tracking

SAMPLE_DIR = Path(__file__).resolve().parent.parent / "sample_logs"


def size(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return path.stat().st_size


@pytest.mark.slow
def test_shipped_samples_are_what_the_simulator_writes(tmp_path: Path) -> None:
    assert verify_samples(SAMPLE_DIR, scratch=tmp_path) == []


def test_samples_cover_every_format_and_stay_small() -> None:
    formats = {spec.fmt for spec in SAMPLES}
    assert formats == set(LogFormat)
    assert {spec.fmt for spec in SAMPLES if spec.scenario == "walk-rough"} == set(LogFormat)
    assert {spec.scenario for spec in SAMPLES} == {
        "walk-rough",
        "identify",
        "crawl",
        "bound-change",
        "push",
    }
    assert any(spec.file == "walk-rough.mcap" for spec in SAMPLES)
    total = 0
    for spec in SAMPLES:
        path = SAMPLE_DIR / spec.file
        assert detect_format(path) is spec.fmt
        assert size(path) < 2_000_000, spec.file
        total += size(path)
    assert total < 8_000_000


def test_the_short_walks_are_the_start_of_the_long_one() -> None:
    long = load_tracking(SAMPLE_DIR / "walk-rough.mcap")
    for name in ("walk-rough.bag", "walk-rough-ros2-sqlite3", "walk-rough-ros2-mcap"):
        short = load_tracking(SAMPLE_DIR / name)
        n = short.t.size
        assert n == 1601
        assert np.array_equal(short.t, long.t[:n])
        assert np.allclose(short.x, long.x[:n], rtol=0, atol=1e-12)
        assert np.allclose(short.xdot, long.xdot[:n], rtol=0, atol=1e-12)


def test_compare_finds_differences(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "c.mcap"
    simulate("walk-rough", a, duration_s=1.0)
    simulate("walk-rough", b, duration_s=1.0, seed=2)
    simulate("walk-rough", c, duration_s=1.5)
    assert compare_logs(a, a) == []
    diff = compare_logs(a, b)
    assert "metadata differ" in diff
    assert any(line.startswith("/odom:") for line in diff)
    assert compare_logs(a, c)[0].startswith("topics")


def test_verify_reports_missing_or_stale_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import impplan_cli.api.sample_logs as samples

    tiny = (
        replace(SAMPLES[0], duration_s=0.5),
        replace(SAMPLES[1], file="walk.bag", duration_s=0.5),
    )
    monkeypatch.setattr(samples, "SAMPLES", tiny)
    shipped = tmp_path / "shipped"
    samples.write_samples(shipped)
    assert verify_samples(shipped, scratch=tmp_path / "scratch1") == []
    (shipped / "expected.json").write_text("other files are left alone")
    (shipped / "walk.bag").unlink()
    simulate("walk-rough", shipped / "walk-rough.mcap", duration_s=0.5, seed=5, force=True)
    problems = verify_samples(shipped, scratch=tmp_path / "scratch2")
    assert "walk.bag: missing" in problems
    assert "walk-rough.mcap: metadata differ" in problems
    assert "walk-rough.mcap: /odom: measured.pose position differ" in problems
    assert not any("expected" in line for line in problems)
    (shipped / "README.md").write_text("edited by hand")
    assert "README.md: not what the samples give; regenerate it" in verify_samples(
        shipped, scratch=tmp_path / "scratch3"
    )


@pytest.mark.parametrize("spec", SAMPLES, ids=[s.file for s in SAMPLES])
def test_samples_carry_their_truth(spec: object) -> None:
    from impplan_cli.api.sample_logs import SampleSpec

    assert isinstance(spec, SampleSpec)
    data = load_tracking(SAMPLE_DIR / spec.file)
    assert data.truth is not None
    assert data.truth["scenario"] == spec.scenario
    assert data.truth["seed"] == spec.seed
    assert data.truth["noise"] is True
