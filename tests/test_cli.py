"""The ``ballbot`` command as installed: version, --set/--stop, options after the subcommand,
use from any folder, "did you mean", aligned tables (issue: outside use, must-show 1)."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

BALLBOT = Path(sys.executable).parent / "ballbot"


def ballbot(*args, cwd, env=None):
    return subprocess.run(
        [str(BALLBOT), *args], cwd=cwd, capture_output=True, text=True, timeout=600, env={**os.environ, **(env or {})}
    )


def test_version_names_the_installed_package(tmp_path):
    from importlib.metadata import version

    r = ballbot("--version", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.strip() == f"ballbot-fmi {version('ballbot-fmi')}"


def test_set_and_stop_change_the_run_and_are_recorded(tmp_path, fmu_dir):
    r = ballbot(
        "run",
        "fall-open-loop",
        "--set",
        "plant.theta0=[0.3, 0.0, 0.0]",
        "--set",
        "plant.m_b=10.0",
        "--stop",
        "0.2",
        "--fmus",
        str(fmu_dir),
        "--out",
        str(tmp_path / "r"),
        cwd=tmp_path,
    )
    summary = json.loads((tmp_path / "r" / "fall-open-loop.json").read_text())
    assert summary["overrides"] == {"stop": 0.2, "plant.theta0": [0.3, 0.0, 0.0], "plant.m_b": 10.0}
    assert summary["stop"] == 0.2 and 0.15 < summary["end_time"] <= 0.2
    with open(tmp_path / "r" / "fall-open-loop.csv", newline="") as f:
        header, row = list(csv.reader(f))[:2]  # matrix elements such as "plant.R_b[1,1]" are quoted
    first = dict(zip(header, row, strict=True))
    b3x = float(first["plant.b3[1]"]) ** 2 + float(first["plant.b3[2]"]) ** 2
    assert abs(b3x - __import__("math").sin(0.3) ** 2) < 1e-12  # the tilt of --set, not the file's
    assert r.returncode == 1 and "t_horizontal" in r.stdout  # its expectation is not met in 0.2 s


def test_set_values_are_validated_like_file_values(tmp_path, fmu_dir):
    cases = [
        (("--set", "ctrl.k=-3"), "[--set ctrl.k] parameter 'k' must be > 0"),
        (("--set", "ctrl.kk=3"), "[--set ctrl.kk] FMU 'GeometricController' has no parameter 'kk'; did you mean 'k'?"),
        (("--set", "ctl.k=3"), "[--set ctl.k] unknown component 'ctl'; did you mean 'ctrl'?"),
        (("--set", "plant.theta0=[0.1, 0.2]"), "[--set plant.theta0] 'theta0' of FMU 'BallbotPlant' has 3 elements"),
        (("--set", 'ctrl.law="pid"'), "[--set ctrl.law] parameter 'law' must be one of computed-torque"),
        (("--set", "k=3"), "write component.variable=value"),
        (
            ("--set", "plant.theta0=[[0.1], [0.2], [0.3]]"),
            "'theta0' of FMU 'BallbotPlant' is a vector of 3 numbers; the value is nested",
        ),
        (("--stop", "1.0005"), "[--stop 1.0005] stop - start = 1.0005 is not a multiple of step = 0.001"),
    ]
    for option, message in cases:
        r = ballbot("run", "push", *option, "--fmus", str(fmu_dir), "--out", str(tmp_path / "r"), cwd=tmp_path)
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, (option, r.stderr)
    assert not (tmp_path / "r" / "push.json").exists()


def test_global_options_work_before_and_after_the_subcommand(tmp_path, fmu_dir):
    for args in (
        ("--fmus", str(fmu_dir), "--out", str(tmp_path / "a"), "run", "fall-open-loop"),
        ("run", "fall-open-loop", "--fmus", str(fmu_dir), "--out", str(tmp_path / "b")),
    ):
        assert ballbot(*args, cwd=tmp_path).returncode == 0
    assert (tmp_path / "a" / "fall-open-loop.json").exists() and (tmp_path / "b" / "fall-open-loop.json").exists()
    assert json.loads((tmp_path / "a" / "fall-open-loop.json").read_text())["overrides"] == {}  # none given


def test_any_working_folder_finds_the_scenarios_and_the_fmus(tmp_path, fmu_dir):
    """Scenarios ship in the package; the FMUs come from $BALLBOT_FMUS or the project's build
    folder, not from the working folder. Without FMUs the message says where it looked and why."""
    elsewhere = tmp_path / "somewhere" / "else"
    elsewhere.mkdir(parents=True)
    r = ballbot("run", "fall-open-loop", cwd=elsewhere, env={"BALLBOT_FMUS": str(fmu_dir)})
    assert r.returncode == 0 and (elsewhere / "results" / "fall-open-loop.json").exists()
    r = ballbot("run", "fall-open-loop", cwd=elsewhere, env={"BALLBOT_FMUS": str(tmp_path / "empty")})
    assert r.returncode == 2 and f"no FMUs in {tmp_path / 'empty'}: run 'ballbot build'" in r.stderr
    r = ballbot("run", "pus", cwd=elsewhere, env={"BALLBOT_FMUS": str(fmu_dir)})
    assert r.returncode == 2 and "unknown scenario 'pus'" in r.stderr and "did you mean push?" in r.stderr
    r = ballbot("run", "./mine.toml", cwd=elsewhere, env={"BALLBOT_FMUS": str(fmu_dir)})
    assert r.returncode == 2 and f"no scenario file {elsewhere / 'mine.toml'}" in r.stderr


def test_list_columns_are_aligned(tmp_path):
    """Every row's thesis, Python FMUs and description start where the header's do, however long
    the names; a scenario of native FMUs only says none."""
    r = ballbot("list", cwd=tmp_path)
    header, *rows = r.stdout.splitlines()
    thesis, python, description = header.index("thesis"), header.index("python-fmus"), header.index("description")
    assert r.returncode == 0 and header.split() == ["scenario", "thesis", "python-fmus", "description"]
    assert len(rows) >= 30
    for row in rows:
        for col in (thesis, python, description):
            assert row[col - 2 : col] == "  " and row[col] != " ", row
        assert row.split()[0] == row[:thesis].strip(), row
    by_name = {row.split()[0]: row[python:description].strip() for row in rows}
    assert by_name["station-smc-s2"] == "none" and by_name["linear-balance"] == "KalmanObserver, LqrController"
