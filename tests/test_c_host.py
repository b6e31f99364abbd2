"""Scenarios in co-simulation hosts that are not a Python process: docs/examples/run_ssp.c over
libcosim's C API (libcosimc, from the libcosimpy wheel) and the plain C master of
docs/examples/run_loop.c, on Linux and, cross-compiled with zig, under wine. The native pipeline
runs with no Python in the process; the pythonfmu FMUs bring up their own interpreter
(fmus/shim); valgrind watches both, and a Python without the FMU's requirements is refused with
one message."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from test_native_plant import _wine, isolated_venv  # noqa: F401  (the fixture: a venv with only the named packages)
from test_ssp import LIBCOSIM_RUN, PLANT, ours_in_jacobi

from fmus.native.build import compiler, compiler_env
from scenarios.engine.master import run
from scenarios.export.c_loop import loop_job
from scenarios.export.ssp import export_ssp
from scenarios.format.scenario import SCENARIO_DIR, load_scenario

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")

HOST = Path(__file__).resolve().parents[1] / "docs" / "examples" / "run_ssp.c"
LOOP = HOST.with_name("run_loop.c")
IN_CI = bool(os.environ.get("CI"))
#: glibc's dynamic loader compares rpath tokens with an SSE2 strncmp that reads whole words past the
#: end of a string (inside its allocation); valgrind 3.19 reports it when a library with an
#: $ORIGIN rpath (numpy's, scipy's) is loaded. Nothing else is suppressed.
LD_SO_SUPPRESSION = """{
   glibc-ld.so-is_dst-strncmp-reads-whole-words
   Memcheck:Addr8
   fun:strncmp
   fun:is_dst
}
"""


@pytest.fixture(scope="module")
def cosim(isolated_venv, tmp_path_factory):  # noqa: F811  (the imported fixture)
    """``(host, python)``: run_ssp compiled against the libcosimc.so of the libcosimpy wheel, and the
    venv's python (libcosimpy, numpy, scipy: the reference runs)."""
    if shutil.which("cc") is None:
        pytest.skip("needs a C compiler")
    py = isolated_venv("libcosimpy", "numpy", "scipy")
    lib = subprocess.run(
        [
            str(py),
            "-c",
            "import libcosimpy, os; print(os.path.join(os.path.dirname(libcosimpy.__file__), 'libcosimc'))",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    exe = tmp_path_factory.mktemp("host") / "run_ssp"
    subprocess.run(
        ["cc", "-O1", "-Wall", "-Werror", "-o", str(exe), str(HOST), f"-L{lib}", "-lcosimc", f"-Wl,-rpath,{lib}"],
        check=True,
    )
    return exe, py


def _env(**extra):
    """The environment without any Python or loader variable (no PYTHONPATH, no LD_PRELOAD)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "LD_", "BALLBOT_FMU_PYTHON"))}
    env.pop("VIRTUAL_ENV", None)
    return {**env, **extra}


def _valgrind(*extra):
    exe = shutil.which("valgrind")
    if exe is None:
        if IN_CI:
            pytest.fail("valgrind is missing: .ci/run installs it")
        pytest.skip("needs valgrind")
    return [exe, "-q", *extra]


def _run(host, package, sc, stop, every, env, prefix=(), timeout=900):
    vr = {v.name: v.valueReference for v in read_model_description(str(sc.components["plant"].fmu)).modelVariables}
    cmd = [
        *prefix,
        str(host),
        str(package),
        repr(sc.step),
        repr(stop),
        str(every),
        "plant",
        *(str(vr[n]) for n in PLANT),
    ]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    rows = np.array([[float(x) for x in line.split()[1:]] for line in r.stdout.splitlines() if line[:1].isdigit()])
    mapped = [line.split(": ")[1] for line in r.stdout.splitlines() if line.startswith("libpython mapped")]
    return r, rows, mapped


def _package(name, fmu_dir, tmp_path):
    sc = load_scenario(SCENARIO_DIR / f"{name}.toml", fmu_dir)
    return sc, export_ssp(sc, tmp_path / f"{name}.ssp")


def test_the_native_pipeline_runs_without_python_and_matches_the_master(cosim, fmu_dir, tmp_path):
    """station-smc-s2 for 15 s in the C host: no libpython in the process (its /proc/self/maps), the
    plant's trajectory equal to our master's (Jacobi, libcosim's fixed-step algorithm) to 1e-12."""
    host, _ = cosim
    sc, package = _package("station-smc-s2", fmu_dir, tmp_path)
    r, theirs, mapped = _run(host, package, sc, sc.stop, 1, _env())
    assert r.returncode == 0, r.stderr[-3000:]
    assert mapped == ["no"]
    ours = ours_in_jacobi(sc, sc.step)
    assert theirs.shape == (round(sc.stop / sc.step), len(PLANT))
    assert np.max(np.abs(ours[1:] - theirs[:-1])) < 1e-12  # our row k is at t_k, theirs after step k + 1
    assert theirs[0, 4] < 0.999 and np.abs(theirs[:, :2]).max() > 0.01  # the tilted start and the motion


def test_the_native_pipeline_is_clean_under_valgrind(cosim, fmu_dir, tmp_path):
    host, _ = cosim
    sc, package = _package("station-smc-s2", fmu_dir, tmp_path)
    r, rows, mapped = _run(host, package, sc, sc.stop, 1000, _env(), _valgrind("--error-exitcode=99"))
    assert r.returncode == 0, r.stderr[-3000:]
    assert mapped == ["no"] and len(rows) == round(sc.stop)


def test_python_fmus_bring_up_their_own_interpreter_in_the_c_host(cosim, fmu_dir, tmp_path):
    """linear-balance (LqrController and KalmanObserver, pythonfmu) in the C host with no preload and
    no Python variable: the FMUs load the interpreter they were built with; the run equals
    libcosimpy's on the same package to 1e-12 and the process exits 0."""
    host, py = cosim
    sc, package = _package("linear-balance", fmu_dir, tmp_path)
    r, theirs, mapped = _run(host, package, sc, sc.stop, sc.record_steps, _env())
    assert r.returncode == 0, r.stderr[-3000:]
    assert mapped == ["yes"]
    job, out = tmp_path / "job.json", tmp_path / "rows.json"
    vr = {v.name: v.valueReference for v in read_model_description(str(sc.components["plant"].fmu)).modelVariables}
    job.write_text(
        json.dumps(
            {"step": round(sc.step * 1e9), "rows": len(theirs), "every": sc.record_steps, "vrs": [vr[n] for n in PLANT]}
        )
    )
    ref = subprocess.run(
        [str(py), "-c", LIBCOSIM_RUN, str(package), str(job), str(out)], capture_output=True, text=True, timeout=600
    )
    assert ref.returncode == 0, ref.stderr[-3000:]
    libcosimpy = np.array(json.loads(out.read_text()))
    assert np.max(np.abs(theirs - libcosimpy)) < 1e-12
    assert np.abs(theirs[:, :2]).max() > 1e-3  # the 5 degree start moved the ball


def test_python_fmus_in_the_c_host_read_and_write_nothing_invalid(cosim, fmu_dir, tmp_path):
    """The same for 1 s under valgrind (Python's own allocator off, as CPython advises for valgrind):
    no invalid read, write or free, also while the instances and the execution are freed."""
    host, _ = cosim
    sc, package = _package("linear-balance", fmu_dir, tmp_path)
    supp = tmp_path / "ld.supp"
    supp.write_text(LD_SO_SUPPRESSION)
    r, rows, mapped = _run(
        host, package, sc, 1.0, 1000, _env(PYTHONMALLOC="malloc"), _valgrind(f"--suppressions={supp}")
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert mapped == ["yes"] and len(rows) == 1
    bad = [
        line
        for line in r.stderr.splitlines()
        if any(k in line for k in ("Invalid read", "Invalid write", "Invalid free", "Mismatched free"))
    ]
    assert bad == [], r.stderr[-5000:]


def test_a_python_without_the_requirements_is_refused_with_one_message(cosim, fmu_dir, tmp_path, isolated_venv):  # noqa: F811
    """BALLBOT_FMU_PYTHON naming a Python with numpy but no scipy: instantiation fails with the
    message that names the variable, the interpreter, what it lacks and the fix (what libcosim
    reports as the package's load error); the host ends with its own failure code, and valgrind
    finds nothing."""
    host, _ = cosim
    bare = isolated_venv("numpy")
    sc, package = _package("linear-balance", fmu_dir, tmp_path)
    r, rows, mapped = _run(
        host, package, sc, 1.0, 1000, _env(BALLBOT_FMU_PYTHON=str(bare)), _valgrind("--error-exitcode=99")
    )
    assert r.returncode == 3, r.stderr[-3000:]  # run_ssp: the package cannot be loaded (not valgrind's 99)
    # the FMU logs it once (libcosim may relay the log line), and libcosim's error repeats it
    messages = [line for line in r.stderr.splitlines() if "this FMU's law is Python" in line]
    assert 1 <= len(messages) <= 2 and "run_ssp: cannot load" in messages[-1], r.stderr[:3000]
    for part in ("BALLBOT_FMU_PYTHON", str(bare), "without the FMU's requirement(s) scipy", "Set BALLBOT_FMU_PYTHON"):
        assert part in messages[-1], messages[-1]


def _loop_rows(stdout):
    return np.array([[float(x) for x in line.split()[1:]] for line in stdout.splitlines() if line[:1].isdigit()])


def test_the_win64_pipeline_under_wine_reproduces_linux(fmu_dir, tmp_path):
    """The win64 DLLs of all four station-smc-s2 components in run_loop.exe (zig) under wine, a
    closed loop for 2 s: the plant's trajectory equals the Linux binaries' in the same host to
    1e-9, and that one equals our master's (Gauss-Seidel, the same order) bit for bit."""
    import copy

    wine = _wine()
    if wine is None:
        if IN_CI:
            pytest.fail("wine is missing: .ci/run installs it")
        pytest.skip("needs wine (Debian package wine)")
    sc = load_scenario(SCENARIO_DIR / "station-smc-s2.toml", fmu_dir)
    record = [("plant", n) for n in PLANT]
    linux, windows = tmp_path / "run_loop", tmp_path / "run_loop.exe"
    subprocess.run(["cc", "-O2", "-Wall", "-Werror", "-o", str(linux), str(LOOP), "-ldl"], check=True)
    subprocess.run(
        compiler("x86_64-windows-gnu") + ["-O2", "-o", str(windows), str(LOOP)],
        check=True,
        cwd=tmp_path,
        env=compiler_env("x86_64-windows-gnu"),  # the machine's one zig libc (fmus.native.build.zig_lib_dir)
    )
    (tmp_path / "linux.job").write_text(loop_job(sc, record))
    (tmp_path / "windows.job").write_text(loop_job(sc, record, lambda p: "Z:" + str(p).replace("/", "\\")))
    lin = subprocess.run(
        [str(linux), str(tmp_path / "linux.job"), "0.001", "2", "1"], capture_output=True, text=True, timeout=300
    )
    assert lin.returncode == 0, lin.stderr[-3000:]
    env = dict(_env(), WINEDEBUG="-all", WINEPREFIX=str(tmp_path / "wineprefix"))
    win = subprocess.run(
        [wine, str(windows), "Z:" + str(tmp_path / "windows.job").replace("/", "\\"), "0.001", "2", "1"],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert win.returncode == 0, win.stderr[-3000:]
    w, x = _loop_rows(win.stdout), _loop_rows(lin.stdout)
    assert w.shape == x.shape == (2000, len(PLANT))
    assert np.max(np.abs(w - x)) < 1e-9
    ours = copy.deepcopy(sc)
    ours.stop, ours.record, ours.record_steps, ours.stop_when = 2.0, record, 1, None
    r = run(ours)
    assert r.status == "ok", r.message
    master = np.array([r.data[f"plant.{n}"] for n in PLANT]).T
    assert np.array_equal(master[1:], x[:-1])  # our row k is at t_k, the host's after step k + 1
    assert x[0, 4] < 0.999 and np.abs(x[:, :2]).max() > 0.01  # the tilted start and the motion
