"""The `flexarm` command line, end to end in tmp_path (docs/verification.md L6.28, §3.9 rows 42–44).

Usage errors exit 2 with a message and no traceback; failures exit 1.  argparse's own
errors and --help leave through SystemExit, so ``cli`` below accepts both forms.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from flexarm import __version__
from flexarm.cli import main
from flexarm.experiments.scenario import builtin_names
from flexarm.sim import SimulationResult

COMMANDS = ("list", "run", "reproduce", "analyze")


def cli(argv, capsys):
    try:
        rc = main(list(argv))
    except SystemExit as exc:  # argparse: usage errors and --help
        rc = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def test_list(capsys):
    rc, out, err = cli(["list"], capsys)
    assert rc == 0 and not err
    lines = out.strip().splitlines()
    assert len(lines) == len(builtin_names())
    for name, line in zip(builtin_names(), lines, strict=True):
        assert line.startswith(name)
    assert "literal" in next(line for line in lines if line.startswith("paper-case1"))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One short `run` shared by the checks below (figures on, analysis off)."""
    out = tmp_path_factory.mktemp("cli-run")
    try:
        rc = main(
            [
                "run",
                "feasible-case2",
                "--out",
                str(out),
                "--set",
                "sim.t_final=0.2",
                "--no-analysis",
            ]
        )
    except SystemExit as exc:  # pragma: no cover - would be a failure
        rc = exc.code
    assert rc == 0
    return out / "feasible-case2"


def test_run_writes_results(run_dir):
    names = {p.name for p in run_dir.iterdir()}
    assert {
        "observer.csv",
        "observer.json",
        "no_observer.csv",
        "no_observer.json",
        "metrics.json",
        "scenario.toml",
        "figures",
    } <= names
    assert "analysis.txt" not in names
    assert not [n for n in names if n.endswith(".tmp")]
    for run in ("observer", "no_observer"):
        res = SimulationResult.load(run_dir / f"{run}.csv")
        assert res.status == "ok" and len(res) == 201
        assert res.metadata["scenario"] == "feasible-case2" and res.metadata["run"] == run
        np.testing.assert_allclose(res.time[-1], 0.2, rtol=1e-12)
    metrics = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["scenario"] == "feasible-case2" and metrics["flexarm_version"] == __version__
    assert set(metrics["runs"]) == {"observer", "no_observer"}
    assert metrics["runs"]["observer"]["status"] == "ok"
    assert "t_final = 0.2" in (run_dir / "scenario.toml").read_text(encoding="utf-8")


def test_run_writes_png_figures(run_dir):
    pngs = sorted(p.name for p in (run_dir / "figures").glob("*.png"))
    assert pngs == ["fig10_inputs.png", "fig11_disturbance.png", "fig8_link1.png", "fig9_link2.png"]
    for name in pngs:
        data = (run_dir / "figures" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000


def test_run_prints_the_section(tmp_path, capsys):
    argv = ["run", "feasible-case1", "--out", str(tmp_path), "--set", "sim.t_final=0.05"]
    argv += ["--set", "controller.nn.gamma=1.0", "--no-figures", "--no-analysis"]
    rc, out, _err = cli(argv, capsys)
    assert rc == 0
    assert "## feasible-case1" in out
    assert f"results written under {tmp_path / 'feasible-case1'}" in out
    folder = tmp_path / "feasible-case1"
    assert not (folder / "figures").exists() and not (folder / "analysis.txt").exists()
    assert "gamma = 1.0" in (folder / "scenario.toml").read_text(encoding="utf-8")
    assert {"composite.csv", "error.csv"} <= {p.name for p in folder.iterdir()}


def test_run_writes_the_analysis(tmp_path, capsys):
    argv = [
        "run",
        "feasible-case2",
        "--out",
        str(tmp_path),
        "--set",
        "sim.t_final=0.01",
        "--no-figures",
    ]
    rc, out, _err = cli(argv, capsys)
    assert rc == 0
    text = (tmp_path / "feasible-case2" / "analysis.txt").read_text(encoding="utf-8")
    assert text.startswith("# analysis of feasible-case2") and "locally stable" in text
    assert "Linear analysis" in out


def test_run_a_toml_file(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text(
        "case = 2\n[sim]\nt_final = 0.02\nsample_period = 0.001\n[reference]\namplitude = 0.1\n"
        '[controller]\ninput_gain = "rigid"\nk1 = [2.0, 2.0]\nk2 = [2.0, 2.0]\n',
        encoding="utf-8",
    )
    rc, _out, _ = cli(
        ["run", str(path), "--out", str(tmp_path / "o"), "--no-figures", "--no-analysis"], capsys
    )
    assert rc == 0 and (tmp_path / "o" / "mine" / "observer.csv").is_file()


def test_unknown_scenario(tmp_path, capsys):
    rc, _out, err = cli(["run", "paper-cas1", "--out", str(tmp_path)], capsys)
    assert rc == 2
    assert "unknown scenario 'paper-cas1'" in err and "did you mean 'paper-case1'" in err
    for name in builtin_names():
        assert name in err
    assert not any(tmp_path.iterdir())


def test_unknown_command(capsys):
    rc, _out, err = cli(["frobnicate"], capsys)
    assert rc == 2
    assert "invalid choice: 'frobnicate'" in err
    for c in COMMANDS:
        assert c in err


def test_no_command(capsys):
    rc, _, err = cli([], capsys)
    assert rc == 2 and "COMMAND" in err


def test_unknown_key(tmp_path, capsys):
    rc, _out, err = cli(
        ["run", "feasible-case2", "--out", str(tmp_path), "--set", "sim.t_finl=0.2"], capsys
    )
    assert rc == 2
    assert "unknown scenario key 'sim.t_finl'; did you mean 'sim.t_final'?" in err
    assert "sim.sample_period" in err  # the valid keys are listed
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--set", "sim.t_final"], "--set expects key=value, got 'sim.t_final'"),
        (["--set", "amplitude=0.1"], "ambiguous scenario key 'amplitude'"),
        (["--set", "sim.t_final=abc"], "cannot parse 'abc'"),
        (
            ["--set", "controller.input_gain=exact"],
            "unknown BuiltinController.input_gain 'exact'; valid: io, rigid",
        ),
    ],
)
def test_bad_overrides_exit_2(tmp_path, capsys, argv, msg):
    rc, _out, err = cli(
        ["run", "feasible-case2", "--out", str(tmp_path), "--no-figures", "--no-analysis", *argv],
        capsys,
    )
    assert rc == 2 and msg in err


def test_unwritable_output_exits_1(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder", encoding="utf-8")
    rc, _out, err = cli(
        [
            "run",
            "feasible-case2",
            "--out",
            str(blocker / "sub"),
            "--set",
            "sim.t_final=0.01",
            "--no-figures",
            "--no-analysis",
        ],
        capsys,
    )
    assert rc == 1 and err.startswith("flexarm: failed:")


def test_bad_points_argument(capsys):
    rc, _, err = cli(["analyze", "paper-case2", "--points", "three"], capsys)
    assert rc == 2 and "invalid int value: 'three'" in err


@pytest.mark.parametrize("points", ["0", "-1"])
def test_points_must_be_positive(capsys, points):
    rc, _, err = cli(["analyze", "feasible-case2", "--points", points], capsys)
    assert rc == 2 and "--points" in err


@pytest.mark.parametrize("argv", [["--help"], *[[c, "--help"] for c in COMMANDS]])
def test_help(argv, capsys):
    rc, out, err = cli(argv, capsys)
    assert rc == 0 and out.startswith("usage: flexarm") and not err


def test_version(capsys):
    rc, out, _ = cli(["--version"], capsys)
    assert rc == 0 and out.strip() == f"flexarm {__version__}"


def test_analyze(capsys):
    rc, out, err = cli(["analyze", "paper-case2", "--points", "3"], capsys)
    assert rc == 0 and not err
    assert out.startswith("# analysis of paper-case2")
    assert "rho design" in out and "UNSTABLE" in out
    assert out.count("worst over θ2: rho design") == 2  # observer and no_observer


def test_analyze_with_override(capsys):
    rc, out, _ = cli(
        [
            "analyze",
            "paper-case2",
            "--points",
            "3",
            "--set",
            "sim.sample_period=0.001",
            "--set",
            "sim.dt=0.001",
        ],
        capsys,
    )
    assert rc == 0 and "rho design" in out


def test_module_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "flexarm", "list"], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert all(name in proc.stdout for name in builtin_names())
    proc = subprocess.run(
        [sys.executable, "-m", "flexarm", "run", "nope"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert (
        proc.returncode == 2
        and "Traceback" not in proc.stderr
        and "unknown scenario 'nope'" in proc.stderr
    )


@pytest.mark.slow
def test_reproduce(tmp_path, capsys):
    """Every built-in scenario at full length: minutes (deselected by default; -m slow)."""
    rc, _out, err = cli(["reproduce", "--out", str(tmp_path), "--no-progress"], capsys)
    assert rc == 0, err
    report = (tmp_path / "report.md").read_text(encoding="utf-8")
    metrics = json.loads((tmp_path / "metrics.json").read_text(encoding="utf-8"))
    assert set(metrics["scenarios"]) == set(builtin_names())
    for name in builtin_names():
        assert f"## {name}" in report
        folder = tmp_path / name
        assert (folder / "metrics.json").is_file() and (folder / "analysis.txt").is_file()
        assert len(list((folder / "figures").glob("*.png"))) >= 4
    assert "The paper's printed configuration does not close on this plant" in report
    for name in ("paper-case1", "paper-case2"):
        runs = metrics["scenarios"][name]["runs"]
        assert all(r["status"] == "diverged" for r in runs.values())
