"""Build every FMU of the project into one folder (default ``build/fmus``).

The components whose law is C (the plants, the geometric controllers and observer, the trajectory
controller, the ripple canceller, the perfect observer, the reference and disturbance sources) are
native FMUs, built by :mod:`fmus.native.build` (FMI 2 here, FMI 3 in ``fmi3/``); those whose law
is Python (the LQR, the Kalman filter, the EKF, the adaptive controller) are pythonfmu FMUs that
ship the library packages they import, with the compiled model library of each platform they have a binary for
(linux64: the one ``pip install`` built; win64: cross-compiled with zig).
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from pythonfmu import FmuBuilder

ROOT = Path(__file__).resolve().parents[1]
#: FMU scripts (in fmus/): the library packages each ships in its resources, and whether it
#: accepts any communication step (the LQR and the Kalman filter are designed for one period)
FMUS = {
    "adaptive_controller.py": (("plant", "controller", "fmus"), True),
    "ekf_observer.py": (("plant", "controller", "observer", "fmus"), True),
    "lqr_controller.py": (("plant", "controller", "observer", "fmus"), False),
    "kalman_observer.py": (("plant", "controller", "observer", "fmus"), False),
}


#: the model names of the pythonfmu FMUs (the rest are native)
PYTHON_FMUS = tuple("".join(w.capitalize() for w in Path(s).stem.split("_")) for s in FMUS)

SHIM_SOURCE = ROOT / "fmus" / "shim" / "fmi2_status_shim.c"


def compile_shim(out_dir):
    """Compile the fmi2Error status shim (see fmus/shim) with the host C compiler."""
    out = Path(out_dir) / "fmi2_status_shim.so"
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("building the FMUs needs a C compiler (cc or gcc) for fmus/shim")
    subprocess.run(
        [
            cc,
            "-shared",
            "-fPIC",
            "-O2",
            "-Wall",
            "-fvisibility=hidden",
            "-o",
            str(out),
            str(SHIM_SOURCE),
            "-ldl",
            "-lpthread",
            "-lm",
        ],
        check=True,
    )
    return out


def variable_table(model_description, packages=()):
    """``resources/fmi_variables.txt`` for the shim: the GUID, the state identity (as
    ``fmus._slave.Slave.state_identity``), the Python version and interpreter of the build (the
    shim's fallback runtime in a host without Python), the packages the FMU ships (each must be in
    its resources) and per variable its value reference, type, causality, variability (one letter
    each) and name, from the model description's XML text."""
    root = ElementTree.fromstring(model_description)
    letters = {
        "parameter": "p",
        "calculatedParameter": "c",
        "input": "i",
        "output": "o",
        "local": "l",
        "independent": "l",
    }
    lines, layout = [f"guid {root.get('guid')}"], []
    for sv in root.find("ModelVariables"):
        typ = next(iter(sv)).tag
        layout.append(f"{sv.get('name')}:{typ}")
        lines.append(
            f"var {sv.get('valueReference')} {typ[0]} {letters[sv.get('causality', 'local')]} "
            f"{sv.get('variability', 'continuous')[0]} {sv.get('name')}"
        )
    from plant._core import lib

    digest = hashlib.sha256(";".join(layout).encode()).hexdigest()[:16]
    lines.insert(1, f"identity {root.get('modelName')}/{digest}/core{lib.bb_version()}")
    # the interpreter a host without Python falls back to (fmus/shim: BALLBOT_FMU_PYTHON first)
    lines.insert(2, f"python {sys.version_info.major}.{sys.version_info.minor} {sys.executable}")
    lines[2:2] = [f"package {p}" for p in packages]
    lines.append(f"end {len(layout)} variables")  # the guard refuses a truncated table
    return "\n".join(lines) + "\n"


def install_shim(fmu, shim, packages=()):
    """Put the shim in front of pythonfmu's linux64 binary inside ``fmu`` and write the shim's
    variable table into its resources (rewrites the zip)."""
    with zipfile.ZipFile(fmu) as z:
        entries = [(i, z.read(i.filename)) for i in z.infolist()]
    md = next(data for info, data in entries if info.filename == "modelDescription.xml")
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("resources/fmi_variables.txt", variable_table(md, packages))
        for info, data in entries:
            name = info.filename
            if name.startswith("binaries/linux64/") and name.endswith(".so"):
                z.writestr(name[:-3] + ".pythonfmu.so", data)
                z.write(shim, name)
            else:
                z.writestr(info, data)
    tmp.replace(fmu)


def compile_windows_model_library(out_dir):
    """The model library (setup.py's sources) as ``ballbot.dll`` for the win64 binary of the pythonfmu
    FMUs, cross-compiled with zig cc."""
    from fmus.native.build import CORE_CFLAGS, compiler, compiler_env

    out = Path(out_dir) / "win64" / "ballbot.dll"
    out.parent.mkdir(parents=True, exist_ok=True)
    kernels = [ROOT / d / "csrc" for d in ("plant", "controller", "observer")]  # as setup.py
    sources = sorted(str(p) for d in kernels for p in d.glob("*.c"))
    subprocess.run(
        compiler("x86_64-windows-gnu")
        + ["-shared", *CORE_CFLAGS, *(f"-I{d}" for d in kernels), *sources, "-o", str(out)],
        check=True,
        capture_output=True,
        cwd=out.parent,
        env=compiler_env("x86_64-windows-gnu"),
    )
    return out


def build_fmu(script, packages, dest, shim=None, variable_step=True, windows_lib=None):
    """Build one FMU from ``script`` shipping the named ``packages`` (folders under the repo root).

    Capability flags: FMU state get/set and serialisation (fmus/_slave.py captures the whole
    run-time state), several instances per process, and variable communication steps unless
    ``variable_step`` is False.
    """
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        shim = shim or compile_shim(tmp)
        files = [_stage(p, tmp, windows_lib) for p in packages] + [_requirements(packages, tmp)]
        fmu = Path(
            FmuBuilder.build_FMU(
                script,
                dest=dest,
                project_files=files,
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
                canHandleVariableCommunicationStepSize=variable_step,
            )
        )
        install_shim(fmu, shim, packages)
    return fmu


def _requirements(packages, tmp):
    """resources/requirements.txt for ``pythonfmu deploy``: what the FMU's host Python needs."""
    req = ["numpy>=1.26"] + (["scipy>=1.10"] if "controller" in packages else [])  # controller/linear.py
    path = Path(tmp) / "req" / "requirements.txt"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(req) + "\n")
    return path


def _stage(package, tmp, windows_lib=None):
    """The folder to ship for ``package``: its Python files; for ``plant`` also the compiled model
    library of each platform (``windows_lib``: the win64 DLL); of ``fmus`` only the shared adapter
    bases (the slave, its state format, the variable tables), so that every FMU
    ships byte-identical copies (fmus/_slave.py checks)."""
    staged = Path(tmp) / "stage" / package
    if staged.exists():
        return staged
    staged.mkdir(parents=True)
    names = (
        ("__init__.py", "_slave.py", "_state.py", "variables.py")
        if package == "fmus"
        else [p.name for p in (ROOT / package).glob("*.py")]
    )
    for name in names:
        shutil.copy2(ROOT / package / name, staged / name)
    if package == "plant":
        from plant._core import library_path

        shutil.copy2(library_path(), staged / library_path().name)
        if windows_lib:
            shutil.copy2(windows_lib, staged / Path(windows_lib).name)
    return staged


def build_all(dest=ROOT / "build" / "fmus", names=None, host_only=False, report=None):
    """Build the FMUs named by script stem or model name (default all); returns the FMU paths.
    ``host_only``: binaries for this host alone, none cross-compiled (the fast test tier).
    ``report``: called with a line per FMU and platform built, with its time, and up front with a
    notice when zig must first build its Windows libc."""
    from fmus.native.build import MODELS, PLATFORMS, build_native, windows_libc_built

    if report and not host_only and not windows_libc_built():
        report("zig builds its MinGW libc for the Windows binaries first: about 3 min, once on this machine")
    native = [n for n in MODELS if not names or n in names]
    host = {v: {k: t for k, t in PLATFORMS[v].items() if t is None} for v in PLATFORMS} if host_only else None
    out = build_native(dest, native, host, report) if native else []
    scripts = {s: v for s, v in FMUS.items() if not names or Path(s).stem in names}
    if scripts:
        with tempfile.TemporaryDirectory() as tmp:
            shim = compile_shim(tmp)
            dll = None if host_only else compile_windows_model_library(tmp)
            for script, (packages, variable_step) in scripts.items():
                t0 = time.perf_counter()
                out.append(build_fmu(ROOT / "fmus" / script, packages, dest, shim, variable_step, dll))
                if report:
                    platforms = "linux64" + ("" if host_only else ", win64")
                    report(f"  {out[-1].stem} (pythonfmu, FMI 2) {platforms}: {time.perf_counter() - t0:.1f} s")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dest", default=str(ROOT / "build" / "fmus"))
    args = ap.parse_args(argv)
    for p in build_all(args.dest):
        print(p)


if __name__ == "__main__":
    main()
