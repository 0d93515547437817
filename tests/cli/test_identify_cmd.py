"""``impplan identify`` on the command line: tables, JSON, outputs, figures, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from impplan_cli.cli import cli
from impplan_cli.files.plan_inputs import load_identified
from tests.clirun import run_cli as run
from tests.identify_synth import PAPER_D, experiment, write_log

K = (800.0, 1000.0)


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    design = [(a, k, x0) for a in ("x", "y") for k in K for x0 in (0.02, 0.04)]
    exp = experiment(
        design, m={"x": 30.0, "y": 30.0}, d=PAPER_D, noise=2e-4, seed=2, fs=200.0, free_s=1.5
    )
    return write_log(tmp_path_factory.mktemp("cli") / "ident.mcap", exp)


@pytest.fixture(scope="module")
def one_k_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    exp = experiment([("x", 1000.0, 0.02), ("x", 1000.0, 0.04)], m={"x": 30.0}, d=PAPER_D, fs=200.0)
    return write_log(tmp_path_factory.mktemp("cli1") / "one_k.mcap", exp)


def test_help_has_an_example() -> None:
    result = CliRunner().invoke(cli, ["identify", "--help"])
    assert result.exit_code == 0
    assert "Example: impplan identify" in result.output
    for option in ("--axes", "--trials", "--mass", "--output", "--plot", "--json", "--force"):
        assert option in result.output


def test_tables(log: Path) -> None:
    result = CliRunner().invoke(cli, ["identify", str(log)])
    assert result.exit_code == 0, result.output
    for text in ("Trials per axis and stiffness", "Identified", "Implied per stiffness"):
        assert text in result.output
    assert "axis z not identified: no trials" in result.output
    assert "800 N/m" in result.output


def test_json_and_output_file(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "res.json"
    code, stdout, _ = run(["identify", str(log), "--axes", "x,y", "--json", "-o", str(out)], capsys)
    assert code == 0
    printed = json.loads(stdout)
    assert json.loads(out.read_text()) == printed
    assert set(printed["axes"]) == {"x", "y"}
    x = printed["axes"]["x"]
    assert x["d_intrinsic"] == pytest.approx(PAPER_D["x"], rel=0.02)
    assert x["m"] == pytest.approx(30.0, rel=0.02)
    assert printed["skipped"] == {}
    # `impplan plan --identified` reads it.
    ident = load_identified(out)
    assert ident.d_intrinsic[0] == pytest.approx(x["d_intrinsic"])
    assert ident.m[1] == pytest.approx(printed["axes"]["y"]["m"])
    # No overwriting without --force; nothing else is written either.
    code, _, err = run(["identify", str(log), "-o", str(out)], capsys)
    assert code == 2
    assert "output exists" in err
    assert err.count("\n") == 1
    code, _, _ = run(["identify", str(log), "-o", str(out), "--force"], capsys)
    assert code == 0


@pytest.mark.slow
def test_plots(log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "plots"
    code, _, err = run(["identify", str(log), "--axes", "x", "--plot", str(folder)], capsys)
    assert code == 0, err
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["identify_summary.png", "identify_x.png", "identify_x_residuals.png"]
    assert all((folder / n).read_bytes()[:4] == b"\x89PNG" for n in names)
    code, _, err = run(["identify", str(log), "--axes", "x", "--plot", str(folder)], capsys)
    assert code == 2
    assert "output exists" in err
    assert sorted(p.name for p in folder.iterdir()) == names
    before = (folder / "identify_x.png").stat().st_ino
    code, _, err = run(
        ["identify", str(log), "--axes", "x", "--plot", str(folder), "--force"], capsys
    )
    assert code == 0, err
    assert (folder / "identify_x.png").stat().st_ino != before  # the folder was replaced whole
    # A folder holding anything else is not written into, even with --force.
    (folder / "notes.txt").write_text("mine")
    code, _, err = run(
        ["identify", str(log), "--axes", "x", "--plot", str(folder), "--force"], capsys
    )
    assert code == 2
    assert "notes.txt" in err
    assert sorted(p.name for p in folder.iterdir()) == sorted([*names, "notes.txt"])


def test_single_stiffness(one_k_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(["identify", str(one_k_log)], capsys)
    assert code == 2
    assert "not separately identifiable on axis x from a single stiffness value" in err
    assert "--mass" in err
    assert err.startswith("Error: ")
    code, stdout, _ = run(["identify", str(one_k_log), "--mass", "x=30", "--json"], capsys)
    assert code == 0
    x = json.loads(stdout)["axes"]["x"]
    assert x["m_fixed"] is True
    assert x["d_intrinsic"] == pytest.approx(PAPER_D["x"], rel=1e-6)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--mass", "heavy"], "--mass must be a number"),
        (["--mass", "q=3"], "--mass names an unknown axis"),
        (["--axes", "x,w"], "unknown axis"),
        (["--trials", "missing.csv"], "cannot read the trials table"),
    ],
)
def test_bad_options(
    log: Path, args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(["identify", str(log), *args], capsys)
    assert code == 2
    assert message in err


def test_no_trials(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from impplan_cli.logs.formats import LogFormat
    from tests.logbuilder import trajectory, write_walk_log

    walk = write_walk_log(tmp_path / "walk.mcap", trajectory(100), LogFormat.MCAP)
    code, _, err = run(["identify", str(walk)], capsys)
    assert code == 2
    assert "no trials found" in err
    assert "--trials FILE" in err


def test_missing_log(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(["identify", "no/such.mcap"], capsys)
    assert code == 2
    assert err.startswith("Error: ")


@pytest.mark.parametrize(
    ("value", "ci", "want"),
    [
        (30.0051, (29.9944, 30.0158), ("30.005", "29.994 .. 30.016")),  # half-width 0.011
        (50.4628, (50.34, 50.58), ("50.46", "50.34 .. 50.58")),  # 0.12
        (1234.5, (1000.0, 1469.0), ("1234", "1000 .. 1469")),  # 234.5
        (30.0, (30.0, 30.0), ("30", "30 .. 30")),  # no width: 4 significant digits
        (float("nan"), (float("nan"), float("nan")), ("nan", "nan .. nan")),
    ],
)
def test_estimates_are_shown_to_their_intervals_precision(
    value: float, ci: tuple[float, float], want: tuple[str, str]
) -> None:
    from impplan_cli.cli.identify_cmd import _with_interval

    assert _with_interval(value, ci) == want


def test_identify_imports_neither_numba_nor_scipy_nor_plotting_nor_dask() -> None:
    """numba (importing it and loading a first compiled loop: about 0.9 s), scipy,
    matplotlib and Dask's distributed would add seconds to `impplan identify` between them:
    without --plot or a scheduler it reads and fits without any of them."""
    import subprocess
    import sys

    code = (
        "import sys; from impplan_cli.cli import main;"
        "sys.argv = ['impplan', 'identify', 'sample_logs/identify.mcap', '--json'];"
        "exec('try:\\n main()\\nexcept SystemExit as e:\\n assert not e.code, e.code');"
        "heavy = ('numba', 'llvmlite', 'scipy', 'matplotlib', 'dask', 'distributed', 'control');"
        "print('HEAVY:' + ','.join(m for m in heavy if m in sys.modules), file=sys.stderr)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stderr.strip().splitlines()[-1] == "HEAVY:"
