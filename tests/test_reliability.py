"""Processes with many FMUs, threads and concurrent runs: every process exits 0, results intact."""

import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest
from conftest import cli_args

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")

THREADS = """
import sys, threading
from pathlib import Path
from scenarios.engine.fmu import FmuInstance
d, errors = Path(sys.argv[1]), []
def work(name):
    try:
        f = FmuInstance(d / f"{name}.fmu", name.lower())
        f.initialize()
        for k in range(200):
            f.slave.doStep(k * 1e-3, 1e-3)
        f.free()
    except Exception as e:
        errors.append(f"{name}: {e!r}")
threads = [threading.Thread(target=work, args=(n,)) for n in
           ("BallbotPlant", "GeometricController", "ReferenceGenerator", "PerfectObserver")]
for t in threads: t.start()
for t in threads: t.join()
print(errors)
sys.exit(1 if errors else 0)
"""


def test_twenty_processes_with_four_fmus_in_four_threads_all_exit_0(fmu_dir):
    """A native plant and three pythonfmu FMUs, each stepped in its own thread and freed; the
    process then exits normally (no abort in the libraries' unload at exit)."""
    _all_processes_exit_0(THREADS, fmu_dir, 20)


def _all_processes_exit_0(script, fmu_dir, n):
    """Run ``script`` in ``n`` Python processes (two at a time); every one must exit 0."""

    def one(_):
        return subprocess.run([sys.executable, "-c", script, str(fmu_dir)], capture_output=True, text=True, timeout=300)

    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(one, range(n)))
    bad = [(r.returncode, r.stdout[-500:], r.stderr[-500:]) for r in runs if r.returncode != 0]
    assert not bad, bad


PLAIN_FMPY = """
import sys, threading
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
paths, errors = sorted(Path(sys.argv[1]).glob("*.fmu")), []
# read (and schema-validate) every description first, in one thread: libxml2 initialises its
# schema types lazily and not thread-safely (xmlSchemaInitTypes), so fmpy's first validations run
# from 13 threads at once spun forever or crashed inside lxml (2 runs in 313; 0 in 678 serial): the host's
descriptions = [read_model_description(str(path)) for path in paths]
start = threading.Barrier(len(paths))
def work(k, path):
    try:
        md = descriptions[k]
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), instanceName=path.stem,
                      modelIdentifier=md.coSimulation.modelIdentifier)
        start.wait(timeout=120)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        for i in range(20):
            s.doStep(i * 5e-3, 5e-3)
        if k % 2:                          # half are freed (fmpy then unloads the library), half left to the exit
            s.terminate()
            s.freeInstance()
    except Exception as e:
        start.abort()                          # the others must not wait for this one
        errors.append(f"{path.stem}: {e!r}")
threads = [threading.Thread(target=work, args=(k, p)) for k, p in enumerate(paths)]
for t in threads: t.start()
for t in threads: t.join()
print(errors)
sys.exit(1 if errors else 0)
"""


def test_every_fmu_instantiated_at_once_through_plain_fmpy_then_the_process_exits_0(fmu_dir):
    """All FMUs of the project, instantiated at the same moment from their own threads through
    fmpy alone (no lock of ours in the host): the guard serialises pythonfmu's imports, and the
    exit, with some instances freed and unloaded and others never freed, does not abort."""
    assert len(list(fmu_dir.glob("*.fmu"))) >= 9
    _all_processes_exit_0(PLAIN_FMPY, fmu_dir, 12)


def test_eight_concurrent_runs_on_a_freshly_built_fmu_folder(fmu_dir, tmp_path):
    """Eight ``ballbot run`` processes start at once on FMUs that were never extracted: the
    extraction is atomic, every run exits 0 and writes complete, passing results."""
    fresh = tmp_path / "fmus"
    fresh.mkdir()
    for f in fmu_dir.glob("*.fmu"):
        shutil.copy2(f, fresh / f.name)
    procs = [
        subprocess.Popen(
            cli_args(str(fresh), str(tmp_path / f"out{k}"), "run", "fall-open-loop", "push"),
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in range(8)
    ]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    assert all(rc == 0 for rc, _ in results), results
    for k in range(8):
        for name in ("fall-open-loop", "push"):
            assert json.loads((tmp_path / f"out{k}" / f"{name}.json").read_text())["passed"]
    folders = [p.name for p in (fresh / ".extracted").iterdir()]
    assert not [n for n in folders if n.startswith(".")], folders  # no half-extracted leftovers
    assert sorted(n.split("-")[0] for n in folders) == [
        "BallbotPlant",
        "DisturbanceSchedule",
        "GeometricController",
        "PerfectObserver",
        "ReferenceGenerator",
    ]  # one each


def _run_and_signal(tmp_path, fmu_dir, signum, out="r"):
    import time

    p = subprocess.Popen(
        cli_args(str(fmu_dir), str(tmp_path / out), "run", "station-ekf-noisy", "push"),  # 10 s at ~2x real time
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while not (tmp_path / out).exists() and time.time() < deadline:  # the run has started
        time.sleep(0.05)
    time.sleep(1.5)
    p.send_signal(signum)
    stdout, stderr = p.communicate(timeout=120)
    return p.returncode, stdout, stderr


def test_ctrl_c_and_sigterm_stop_the_batch_and_keep_the_partial_results(tmp_path, fmu_dir):
    import signal

    for signum, code, name in ((signal.SIGINT, 130, "SIGINT"), (signal.SIGTERM, 143, "SIGTERM")):
        rc, stdout, stderr = _run_and_signal(tmp_path, fmu_dir, signum, out=name)
        assert rc == code, (rc, stderr[-2000:])
        assert "interrupted at t = " in stdout and f"({name})" in stdout
        assert "Traceback" not in stderr and "FATAL" not in stdout + stderr
        summary = json.loads((tmp_path / name / "station-ekf-noisy.json").read_text())
        assert summary["status"] == "interrupted" and not summary["passed"]
        assert all(not c["evaluated"] for c in summary["expectations"].values())
        assert 0 < summary["end_time"] < 10.0
        assert not (tmp_path / name / "push.json").exists()  # the batch stopped


def test_an_unwritable_results_folder_is_refused_before_running(tmp_path, fmu_dir):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = subprocess.run(
        cli_args(str(fmu_dir), str(blocker / "r"), "run", "fall-open-loop"),
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "error: results folder" in r.stderr and "Traceback" not in r.stderr


def test_an_fmu_without_its_binary_for_this_platform_is_refused_before_the_run(tmp_path, fmu_dir):
    import zipfile

    d = tmp_path / "fmus"
    d.mkdir()
    with zipfile.ZipFile(fmu_dir / "BallbotPlant.fmu") as src, zipfile.ZipFile(d / "BallbotPlant.fmu", "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/linux64/"):
                dst.writestr(item, src.read(item.filename))
    r = subprocess.run(
        cli_args(str(d), str(tmp_path / "r"), "run", "fall-open-loop"),
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr  # refused before anything runs
    assert (
        "[components.plant.fmu] BallbotPlant.fmu has no binary for linux64 (it has: c-code, darwin64, win64)"
        in r.stderr
    )


def test_a_signal_while_the_command_starts_or_validates_ends_it_quietly(tmp_path, fmu_dir):
    """SIGINT or SIGTERM at any moment of ``ballbot run``'s start (modules loading, the scenario
    validating) ends it with 130 or 143, no traceback and nothing run; never a lost signal (a run
    to the end) or a death by the signal. Python's own start-up, before any code of the package,
    is not tested: each delay counts from the moment the package's handlers are installed (SIGTERM
    caught, read from /proc/PID/status), so a slow start on a loaded machine does not move the
    window."""
    import signal
    import time
    from pathlib import Path

    def wait_for_handlers(pid):
        bit, deadline = 1 << (signal.SIGTERM - 1), time.monotonic() + 60
        while time.monotonic() < deadline:
            with open(f"/proc/{pid}/status") as f:
                caught = int(next(line for line in f if line.startswith("SigCgt:")).split()[1], 16)
            if caught & bit:
                return
            time.sleep(0.001)
        raise AssertionError("ballbot did not install its signal handlers within 60 s")

    exe = Path(sys.executable).parent / "ballbot"  # the installed command
    for signum in (signal.SIGINT, signal.SIGTERM):
        for delay in (0.0, 0.03, 0.08, 0.13, 0.23, 0.43):
            p = subprocess.Popen(
                [str(exe), "--fmus", str(fmu_dir), "--out", str(tmp_path / "r"), "run", "station-ekf-noisy"],
                cwd=tmp_path,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            wait_for_handlers(p.pid)
            time.sleep(delay)
            p.send_signal(signum)
            stdout, stderr = p.communicate(timeout=120)
            assert p.returncode == 128 + signum and "Traceback" not in stderr, (signum, delay, p.returncode, stderr)
            summary = tmp_path / "r" / "station-ekf-noisy.json"  # 10 s at ~3x real time: still running
            if summary.exists():  # the signal came once the run had started
                assert json.loads(summary.read_text())["status"] == "interrupted"
                summary.unlink()


def test_a_signal_that_a_library_wraps_into_its_own_error_still_ends_the_command_as_a_signal():
    """The signal lands in Python code that ctypes runs while it converts an argument (as numpy's
    ndpointer does when the scenario validates through the C kernels): ctypes reports it as
    ``ArgumentError: argument 1: Interrupted: 2``, an ordinary error. The command still ends
    with 130 and "interrupted (SIGINT)", not with exit 1 and that error."""
    code = """
import ctypes, os, signal, sys
import scenarios.command.entry as entry
import scenarios.command.cli as cli

class Arg:
    @classmethod
    def from_param(cls, value):
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs at the next bytecode, in here
        return ctypes.c_double(value)

libm = ctypes.CDLL(None)
libm.cos.argtypes, libm.cos.restype = [Arg], ctypes.c_double
cli.cmd_list = lambda args: libm.cos(1.0) and 0
sys.argv = ["ballbot", "list"]
sys.exit(entry.main())
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert (r.returncode, r.stderr.strip()) == (130, "interrupted (SIGINT)"), (r.returncode, r.stderr)
