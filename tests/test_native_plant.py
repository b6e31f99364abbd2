"""The native plant FMUs in other tools: no Python inside, other hosts, sources, platforms, FMI checks.

Each test uses only the .fmu file (and, where a host needs it, a venv of its own), as a user of
another modelling tool would; the library (the same C core through ctypes) is the reference.
"""

import json
import math
import os
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmus.native.build import CFLAGS, MODELS, PLATFORMS, compiler, compiler_env, fmi_headers
from plant import OUTPUTS, BallbotPlant, InitialState

pytestmark = pytest.mark.slow  # the full tier only: see README (fast tier: pytest -m "not slow")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "run_plant.c"
REAL_OUTPUTS = [n for n, _, _ in OUTPUTS.scalars()]
#: the open-loop fall of scenarios/catalogue/fall-open-loop.toml (5-5-1 initial state)
FALL = InitialState(theta0=(0.5235987755982988, 0.6981317007977318, 1.9198621771937625), omega_b0=(0.2, 0.1, 0.05))
FALL_START = {
    **{f"theta0[{i + 1}]": v for i, v in enumerate(FALL.theta0)},
    **{f"omega_b0[{i + 1}]": v for i, v in enumerate(FALL.omega_b0)},
}
IN_CI = bool(os.environ.get("CI"))


def native_fmus(fmu_dir):
    return [fmu_dir / f"{n}.fmu" for n in MODELS] + [fmu_dir / "fmi3" / f"{n}.fmu" for n in MODELS]


def library_fall(steps, h=1e-3):
    """Real outputs of the library plant after each of ``steps`` steps of the open-loop fall."""
    lib = BallbotPlant(initial=FALL, warn=lambda m: None)
    rows = []
    for _ in range(steps):
        lib.advance(h)
        rows.append(lib.y.copy())
    return np.array(rows)


@pytest.fixture(scope="session")
def isolated_venv(tmp_path_factory):
    """``isolated_venv(*packages)``: the python of a fresh venv with only those packages (and their
    dependencies) from the package registry; neither the project nor numba is in it."""
    made = {}

    def make(*packages):
        if packages not in made:
            d = tmp_path_factory.mktemp("venv")
            subprocess.run([sys.executable, "-m", "venv", str(d)], check=True)
            py = d / "bin" / "python"
            subprocess.run([str(py), "-m", "pip", "install", "-q", *packages], check=True, timeout=900)
            probe = subprocess.run(
                [
                    str(py),
                    "-c",
                    "import importlib.util as u; print([m for m in ('numba', 'plant', "
                    "'controller', 'pythonfmu') if u.find_spec(m)])",
                ],
                capture_output=True,
                text=True,
                cwd=d,
            )
            assert probe.stdout.strip() == "[]", probe.stdout  # really nothing of ours
            made[packages] = py
        return made[packages]

    return make


# --- no Python ------------------------------------------------------------------------------------
def test_the_native_fmus_hold_no_python_and_binaries_for_every_platform(fmu_dir):
    for path in native_fmus(fmu_dir):
        fmi = 3 if path.parent.name == "fmi3" else 2
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
        assert not [n for n in names if n.endswith((".py", ".pyc")) or n.startswith("resources/")], path
        assert "documentation/index.html" in names and "sources/config.h" in names
        for platform in PLATFORMS[fmi]:
            ext = ".dylib" if "darwin" in platform else (".dll" if "win" in platform else ".so")
            assert f"binaries/{platform}/{path.stem}{ext}" in names, (path, platform)
        md = read_model_description(str(path))
        assert float(md.defaultExperiment.stepSize) == 1e-3
        files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
        assert {f"fmi{fmi}.c", "ballbot_model.c", "fmu.c", f"{MODELS[path.stem].part}.c"} <= set(files)
        assert all(f"sources/{f}" in names for f in files)


@pytest.mark.skipif(shutil.which("readelf") is None, reason="needs readelf (binutils)")
def test_the_linux_binary_links_no_libpython(fmu_dir, tmp_path):
    for path in native_fmus(fmu_dir):
        d = Path(extract(str(path), unzipdir=str(tmp_path / path.parent.name / path.stem)))
        so = next((d / "binaries").glob("*linux*/*.so"))
        needed = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
        libs = [line.split("[")[1].rstrip("]") for line in needed.splitlines() if "(NEEDED)" in line]
        assert libs and all(lib.startswith(("libc.so", "libm.so")) for lib in libs), libs


def test_fmpy_alone_runs_the_open_loop_fall(fmu_dir, isolated_venv, tmp_path):
    """In a venv with only fmpy: simulate_fmu equals the library to 1e-12 at every step."""
    py = isolated_venv("fmpy")
    out = tmp_path / "fall.json"
    script = (
        f"import json, fmpy; r = fmpy.simulate_fmu({str(fmu_dir / 'BallbotPlant.fmu')!r}, stop_time=0.3, "
        f"step_size=1e-3, output_interval=1e-3, start_values={FALL_START!r}, output={REAL_OUTPUTS!r}); "
        f"json.dump([[float(x) for x in row] for row in r], open({str(out)!r}, 'w'))"
    )
    subprocess.run([str(py), "-c", script], check=True, timeout=300, cwd=tmp_path)
    rows = np.array(json.loads(out.read_text()))
    assert rows.shape == (301, 1 + len(REAL_OUTPUTS))
    np.testing.assert_allclose(rows[1:, 1:], library_fall(300), rtol=0, atol=1e-12)


def _compile_host(tmp_path, target=None):
    if target is None:
        exe = tmp_path / "run_plant"
        subprocess.run(["cc", "-O1", "-Wall", "-Werror", "-o", str(exe), str(EXAMPLE), "-ldl"], check=True)
    else:
        exe = tmp_path / "run_plant.exe"
        subprocess.run(
            compiler(target) + ["-O1", "-o", str(exe), str(EXAMPLE)], check=True, cwd=tmp_path, env=compiler_env(target)
        )
    return exe


def _host_args(fmu_dir, tmp_path):
    fmu = fmu_dir / "BallbotPlant.fmu"
    unzipped = Path(extract(str(fmu), unzipdir=str(tmp_path / "plant")))
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return unzipped, [md.guid, str(vr["theta0[1]"]), str(vr["b3[3]"]), "0.3", "0.2"]


def _host_trajectory(stdout):
    rows = [line.split() for line in stdout.splitlines() if line and line[0].isdigit()]
    return np.array([[float(t), float(b)] for t, b in rows])


def _library_b3z(theta=0.3, steps=200):
    lib = BallbotPlant(initial=InitialState(theta0=(theta, 0.0, 0.0)), warn=lambda m: None)
    out = []
    for k in range(steps):
        lib.advance(1e-3)
        if (k + 1) % 10 == 0:
            out.append(lib.output("b3[3]"))
    return np.array(out)


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_a_c_host_runs_the_plant_without_preload_under_valgrind(fmu_dir, tmp_path):
    """docs/examples/run_plant.c: dlopen, no LD_PRELOAD, no PYTHON* variables; valgrind finds no
    errors and no definite leaks, main returns 0, and the numbers are the library's bit for bit."""
    exe = _compile_host(tmp_path)
    unzipped, args = _host_args(fmu_dir, tmp_path)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "LD_"))}
    valgrind = shutil.which("valgrind")
    if valgrind is None and IN_CI:
        pytest.fail("valgrind is missing: .ci/run installs it")
    cmd = (
        [valgrind, "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite", "-q"]
        if valgrind
        else []
    ) + [str(exe), str(unzipped), *args]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    traj = _host_trajectory(out.stdout)
    np.testing.assert_array_equal(traj[:, 1], _library_b3z())
    assert traj[-1, 1] < math.cos(0.3)  # the body did fall further


def test_libcosim_runs_the_plant(fmu_dir, isolated_venv, tmp_path):
    """libcosim (libcosimpy from PyPI) in a venv without numba or the project: same state as the
    library after 0.2 s."""
    py = isolated_venv("libcosimpy")
    fmu = fmu_dir / "BallbotPlant.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = ["b3[1]", "b3[2]", "b3[3]", "omega_b[1]", "p[1]", "energy"]
    out = tmp_path / "cosim.json"
    script = f"""
import json
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
ex = CosimExecution.from_step_size(step_size=1_000_000)                 # 1 ms in ns
i = ex.add_local_slave(CosimLocalSlave(fmu_path={str(fmu)!r}, instance_name="plant"))
ex.real_initial_value(i, {vr["theta0[1]"]}, 0.3)
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
assert ex.simulate_until(target_time=200_000_000)
json.dump(obs.last_real_values(i, {[vr[n] for n in names]!r}), open({str(out)!r}, "w"))
"""
    subprocess.run([str(py), "-c", script], check=True, timeout=300, cwd=tmp_path)
    got = json.loads(out.read_text())
    lib = BallbotPlant(initial=InitialState(theta0=(0.3, 0.0, 0.0)), warn=lambda m: None)
    for _ in range(200):
        lib.advance(1e-3)
    np.testing.assert_allclose(got, [lib.output(n) for n in names], rtol=0, atol=1e-12)


# --- from sources ---------------------------------------------------------------------------------
@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
@pytest.mark.parametrize("fmi", [2, 3])
def test_a_build_from_sources_gives_the_shipped_results(fmu_dir, tmp_path, fmi):
    """Unzip, remove binaries/, compile sources/ with the line of docs/other-tools.md, zip again:
    the rebuilt FMU's trajectory equals the shipped binary's to 1e-12."""
    shipped = fmu_dir / ("fmi3" if fmi == 3 else "") / "BallbotPlant.fmu"
    d = Path(extract(str(shipped), unzipdir=str(tmp_path / "src")))
    shutil.rmtree(d / "binaries")
    platform = "linux64" if fmi == 2 else "x86_64-linux"
    (d / "binaries" / platform).mkdir(parents=True)
    sources = sorted(str(p) for p in (d / "sources").glob("*.c"))
    cmd = [
        "cc",
        "-shared",
        "-fPIC",
        *CFLAGS,
        *(["-DFMI_VERSION=3"] if fmi == 3 else []),
        f"-I{d / 'sources'}",
        f"-I{fmi_headers(fmi)}",
        *sources,
        "-lm",
        "-o",
        str(d / "binaries" / platform / "BallbotPlant.so"),
    ]
    assert " ".join(CFLAGS) in (ROOT / "docs" / "other-tools.md").read_text()  # the documented line
    subprocess.run(cmd, check=True)
    rebuilt = tmp_path / "BallbotPlant.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for p in sorted(d.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(d).as_posix())
    start = FALL_START if fmi == 2 else {"theta0": list(FALL.theta0), "omega_b0": list(FALL.omega_b0)}
    outputs = ["energy", "p"] if fmi == 3 else ["energy", "p[1]", "p[2]"]
    runs = [
        simulate_fmu(str(f), stop_time=0.3, step_size=1e-3, output_interval=1e-3, start_values=start, output=outputs)
        for f in (shipped, rebuilt)
    ]
    for name in outputs:
        np.testing.assert_allclose(runs[1][name], runs[0][name], rtol=0, atol=1e-12)


def test_fmi3_arrays_give_the_fmi2_trajectory(fmu_dir):
    r2 = simulate_fmu(
        str(fmu_dir / "BallbotPlant.fmu"),
        stop_time=0.3,
        step_size=1e-3,
        output_interval=1e-3,
        start_values=FALL_START,
        output=[f"R_b[{i},{j}]" for i in (1, 2, 3) for j in (1, 2, 3)],
    )
    r3 = simulate_fmu(
        str(fmu_dir / "fmi3" / "BallbotPlant.fmu"),
        stop_time=0.3,
        step_size=1e-3,
        output_interval=1e-3,
        start_values={"theta0": list(FALL.theta0), "omega_b0": list(FALL.omega_b0)},
        output=["R_b"],
    )
    assert r3["R_b"].shape == (301, 3, 3)  # one 3x3 array variable
    for i in (1, 2, 3):
        for j in (1, 2, 3):
            np.testing.assert_array_equal(r3["R_b"][:, i - 1, j - 1], r2[f"R_b[{i},{j}]"])


# --- other platforms ------------------------------------------------------------------------------
def _wine():
    for p in (shutil.which("wine64"), "/usr/lib/wine/wine64", shutil.which("wine")):
        if p and Path(p).exists():
            return p
    return None


def test_the_win64_binary_under_wine_reproduces_linux64(fmu_dir, tmp_path):
    """A Windows host cross-compiled with zig loads binaries/win64/BallbotPlant.dll under wine:
    its trajectory equals the Linux one to 1e-9."""
    wine = _wine()
    if wine is None:
        if IN_CI:
            pytest.fail("wine is missing: .ci/run installs it")
        pytest.skip("needs wine (Debian package wine)")
    linux = subprocess.run(
        [
            str(_compile_host(tmp_path)),
            *map(str, [_host_args(fmu_dir, tmp_path)[0], *_host_args(fmu_dir, tmp_path)[1]]),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    exe = _compile_host(tmp_path, "x86_64-windows-gnu")
    unzipped, args = _host_args(fmu_dir, tmp_path)
    env = dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(tmp_path / "wineprefix"))
    out = subprocess.run(
        [wine, str(exe), "Z:" + str(unzipped).replace("/", "\\"), *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    win, lin = _host_trajectory(out.stdout), _host_trajectory(linux.stdout)
    assert win.shape == lin.shape == (20, 2)
    np.testing.assert_allclose(win[:, 1], lin[:, 1], rtol=0, atol=1e-9)


#: FMI 2 model-exchange functions: a co-simulation-only FMU need not export them (FMI 2.0, 2.1.2)
FMI2_ME_ONLY = {
    "fmi2EnterEventMode",
    "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep",
    "fmi2SetTime",
    "fmi2SetContinuousStates",
    "fmi2GetDerivatives",
    "fmi2GetEventIndicators",
    "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
}


def _fmi_functions(fmi):
    """Every function the FMI header exports (FMI 3: all of them, as this FMU implements them)."""
    header = (fmi_headers(fmi) / f"fmi{fmi}Functions.h").read_text()
    names = set()
    for line in header.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0] == f"FMI{fmi}_Export" and parts[1].endswith("TYPE"):
            names.add(parts[2].rstrip(";"))
    return names - FMI2_ME_ONLY if fmi == 2 else names


def _macho_exports(data):
    """(cpu type, external defined symbol names) of a 64-bit Mach-O dynamic library."""
    magic, cputype, _, filetype, ncmds, _, _, _ = struct.unpack_from("<IiiIIIII", data, 0)
    assert magic == 0xFEEDFACF and filetype == 6  # MH_MAGIC_64, MH_DYLIB
    off, names = 32, set()
    for _ in range(ncmds):
        cmd, size = struct.unpack_from("<II", data, off)
        if cmd == 0x2:  # LC_SYMTAB
            symoff, nsyms, stroff, _ = struct.unpack_from("<IIII", data, off + 8)
            for k in range(nsyms):
                strx, ntype, sect, _, _ = struct.unpack_from("<IBBhQ", data, symoff + 16 * k)
                if ntype & 0x01 and (ntype & 0x0E) == 0x0E:  # N_EXT, N_SECT
                    end = data.index(b"\0", stroff + strx)
                    names.add(data[stroff + strx : end].decode().lstrip("_"))
        off += size
    return cputype, names


def _pe_exports(data):
    """(machine, exported names) of a PE32+ DLL."""
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    assert data[pe : pe + 4] == b"PE\0\0"
    machine, nsec, _, _, _, opt_size, _ = struct.unpack_from("<HHIIIHH", data, pe + 4)
    opt = pe + 24
    assert struct.unpack_from("<H", data, opt)[0] == 0x20B  # PE32+
    export_rva = struct.unpack_from("<I", data, opt + 112)[0]
    sections = [struct.unpack_from("<8sIIII", data, opt + opt_size + 40 * i) for i in range(nsec)]

    def at(rva):
        for _, vsize, va, rsize, raw in sections:
            if va <= rva < va + max(vsize, rsize):
                return rva - va + raw
        raise ValueError(rva)

    e = at(export_rva)
    n_names = struct.unpack_from("<I", data, e + 24)[0]  # NumberOfNames
    names_rva = struct.unpack_from("<I", data, e + 32)[0]  # AddressOfNames
    out = set()
    for k in range(n_names):
        p = at(struct.unpack_from("<I", data, at(names_rva) + 4 * k)[0])
        out.add(data[p : data.index(b"\0", p)].decode())
    return machine, out


def test_windows_and_macos_binaries_have_the_format_and_every_fmi_function(fmu_dir):
    """No Mac here to run the darwin binaries: check their Mach-O format, CPU and exports (and the
    Windows DLL's PE exports); only FMI functions are exported, not the model core's."""
    cpu = {"x86_64": 0x01000007, "aarch64": 0x0100000C}
    for path in native_fmus(fmu_dir):
        fmi = 3 if path.parent.name == "fmi3" else 2
        wanted = _fmi_functions(fmi)
        with zipfile.ZipFile(path) as z:
            for platform in PLATFORMS[fmi]:
                if "linux" in platform:
                    continue
                name = next(n for n in z.namelist() if n.startswith(f"binaries/{platform}/"))
                data = z.read(name)
                if "darwin" in platform:
                    cputype, exports = _macho_exports(data)
                    assert cputype == cpu["aarch64" if platform.startswith("aarch64") else "x86_64"], name
                else:
                    machine, exports = _pe_exports(data)
                    assert machine == 0x8664, name
                assert wanted <= exports, (name, sorted(wanted - exports))
                assert not [s for s in exports if s.startswith("bb_")], name


# --- FMI checks ------------------------------------------------------------------------------------
def test_fmpy_validation_is_clean_for_fmi2_and_fmi3(fmu_dir):
    for path in native_fmus(fmu_dir):
        assert validate_fmu(str(path)) == [], path


def test_fmutool_check_is_clean(fmu_dir, isolated_venv):
    """fmu-manipulation-toolbox's checks on every FMU of the project: native and pythonfmu, FMI 2 and 3."""
    py = isolated_venv("fmu-manipulation-toolbox")
    fmutool = py.parent / "fmutool"
    for path in sorted(fmu_dir.glob("*.fmu")) + sorted(fmu_dir.glob("fmi3/*.fmu")):
        out = subprocess.run(
            [str(fmutool), "-input", str(path), "-check"], capture_output=True, text=True, timeout=300, cwd=path.parent
        )
        text = out.stdout + out.stderr
        assert out.returncode == 0 and "No semantic error" in text, text
        assert "ERROR" not in text and "WARNING" not in text, text
