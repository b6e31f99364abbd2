"""Build the native (Python-free) FMUs, FMI 2.0 and FMI 3.0, each from the C sources it ships.

One declaration of each FMU's variables (:mod:`fmus.native.components`, from the library's
parameter dataclasses and signal tables, which carry units and descriptions) gives ``config.h``
(value references, storage offsets, start values), both model descriptions and
``documentation/index.html``. The C sources are the model core (``plant/csrc``), the kernels
the model part calls (``controller/csrc``, ``observer/csrc``), the FMI layer (``fmu.c``), the
model part (``plant_fmu.c``, ``controller_fmu.c``, ...) and one file per FMI version
(``fmi2.c``, ``fmi3.c``).

Binaries: the host's C compiler for Linux; Windows and macOS cross-compiled with zig
(``python -m ziglang cc``, the ``ziglang`` package from PyPI). The FMU also ships
``sources/`` so that a tool can build it for another platform (docs/other-tools.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import html
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import uuid
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from plant import PARAMETER_SETS, BallbotParams
from plant.system import MAX_SUBSTEPS, plant_outputs

from ..variables import UNITS
from .components import BOUNDS, MODELS

__all__ = [
    "MODELS",
    "build_native",
    "build_native_fmu",
    "CFLAGS",
    "CORE_CFLAGS",
    "PLATFORMS",
    "fmi_headers",
    "compiler",
]

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
CORE = ROOT / "plant" / "csrc"
#: the C flags of the model core (setup.py reads the same file), plus hidden core symbols in an FMU
CORE_CFLAGS = (CORE / "cflags.txt").read_text().split()
CFLAGS = CORE_CFLAGS + ["-DBB_API="]
#: the model core and the FMI layer, in every native FMU
CORE_SOURCES = sorted(CORE.glob("*.[ch]"))
LAYER_SOURCES = [
    HERE / "fmu.h",
    HERE / "fmu.c",
    HERE / "log_categories.h",
    HERE / "ballbot_params.h",
    HERE / "reference_params.h",
]
#: the log categories (log_categories.h, the one list the C layer uses too): (status, name, description)
LOG_CATEGORIES = re.findall(r'X\((ST_\w+), "(\w+)", "([^"]*)"\)', (HERE / "log_categories.h").read_text())
#: binaries folder -> zig target (None: the host compiler), per FMI version
PLATFORMS = {
    2: {"linux64": None, "win64": "x86_64-windows-gnu", "darwin64": "x86_64-macos"},
    3: {
        "x86_64-linux": None,
        "x86_64-windows": "x86_64-windows-gnu",
        "x86_64-darwin": "x86_64-macos",
        "aarch64-darwin": "aarch64-macos",
    },
}
EXT = {"linux": ".so", "windows": ".dll", "darwin": ".dylib"}


def fmi3_groups(vs):
    """FMI 3 variables: consecutive ``name[i]`` / ``name[i,j]`` scalars as one array each."""
    groups = []
    for v in vs:
        if groups and v.index and groups[-1][0].base == v.base:
            groups[-1].append(v)
        else:
            groups.append([v])
    return groups


def _shape(group):
    idx = [v.index for v in group]
    return tuple(max(i[k] for i in idx) for k in range(len(idx[0]))) if idx[0] else ()


# --- config.h ----------------------------------------------------------------------------------
def _c_causality(c):
    return {
        "parameter": "C_PARAMETER",
        "input": "C_INPUT",
        "output": "C_OUTPUT",
        "local": "C_LOCAL",
        "independent": "C_INDEPENDENT",
        "calculatedParameter": "C_CALCULATED",
    }[c]


def _c_type(t):
    return {"Real": "T_REAL", "Integer": "T_INT", "Boolean": "T_BOOL", "String": "T_STRING"}[t]


def _c_name(base):
    """The C identifier of a variable's base name (``true.R_b`` -> ``true_R_b``)."""
    return re.sub(r"\W", "_", base)


def config_h(model, tokens):
    """config.h of ``model``: its macros, the storage offset ``V_<name>`` of every variable (-1 for
    an optional name it does not declare), start values and the FMI 2 and FMI 3 variable tables."""
    vs = model.variables
    first = {}
    for v in vs:
        first.setdefault(_c_name(v.base), v.offset)
    numeric = [v for v in vs if v.type != "String"]
    strings = [v for v in vs if v.type == "String"]
    lines = [
        f"/* {model.name}: variables of the native FMU, written by fmus/native/build.py from the Python",
        " * library's tables (fmus/native/components.py). Do not edit. */",
        "#ifndef BALLBOT_CONFIG_H",
        "#define BALLBOT_CONFIG_H",
        "",
        f'#define MODEL_IDENTIFIER "{model.name}"',
        f'#define MODEL_HEADER "{model.part}.h"',
        *(f"#define {k} {v}" for k, v in model.defines.items()),
        f"#define N_STORE {len(numeric)}",
        f"#define N_STRINGS {len(strings)}",
        "#if defined(FMI_VERSION) && FMI_VERSION == 3",
        f'#define INSTANTIATION_TOKEN "{tokens[3]}"',
        "#else",
        f'#define INSTANTIATION_TOKEN "{tokens[2]}"',
        "#endif",
        "",
        "/* storage offset of each variable (first element of a vector; -1: not in this model) */",
    ]
    lines += [f"#define V_{n} {o}" for n, o in first.items()]
    lines += [f"#define V_{n} -1" for n in model.optional if n not in first]
    lines += ["", "#ifdef CONFIG_START_VALUES  /* only the layer (fmu.c) needs these */"]
    lines += ["static const double START_VALUES[N_STORE] = {"]
    lines += [f"    {float(v.start)!r},  /* {v.name} */" for v in numeric]
    lines += ["};"]
    if strings:
        lines += [
            "static const char *const START_STRINGS[N_STRINGS] = {" + ", ".join(f'"{v.start}"' for v in strings) + "};"
        ]
    lines += ["#endif", ""]
    if model.part == "plant_fmu":
        lines += _plant_output_map(model)
    lines += [
        "/* FMI 2: one variable per scalar, value reference = position */",
        "#define FMI2_VARIABLES { \\",
    ]
    lines += [
        f'    {{{i}, "{v.name}", {_c_type(v.type)}, {_c_causality(v.causality)}, {v.offset}, 1}}, \\'
        for i, v in enumerate(vs)
    ]
    lines += [
        "}",
        "/* FMI 3: time (0), then one variable per array */",
        "#define FMI3_VARIABLES { \\",
        '    {0, "time", T_REAL, C_INDEPENDENT, 0, 1}, \\',
    ]
    lines += [
        f'    {{{i + 1}, "{g[0].base if g[0].index else g[0].name}", {_c_type(g[0].type)}, '
        f"{_c_causality(g[0].causality)}, {g[0].offset}, {len(g)}}}, \\"
        for i, g in enumerate(fmi3_groups(vs))
    ]
    lines += ["}", "", "#endif", ""]
    return "\n".join(lines)


def _plant_output_map(model):
    """The plant part's map from its Real outputs to the core's output vector (bb_fill_outputs)."""
    outputs = [v for v in model.variables if v.causality == "output" and v.type == "Real"]
    layout = plant_outputs(model.defines["N_WHEELS"])
    y_index = {n: layout.index(n) for n, _, _ in layout.scalars()}
    assert [v.offset for v in outputs] == list(range(outputs[0].offset, outputs[0].offset + len(outputs)))
    return [
        f"#define N_REAL_OUTPUTS {len(outputs)}",
        f"#define V_OUTPUTS {outputs[0].offset}",
        "#ifdef CONFIG_MODEL_DATA  /* only the model part (plant_fmu.c) needs these */",
        "/* index of each real output in the core's output vector (bb_fill_outputs) */",
        "static const int OUTPUT_Y[N_REAL_OUTPUTS] = {" + ", ".join(str(y_index[v.name]) for v in outputs) + "};",
        "#endif",
        "",
    ]


# --- model descriptions ------------------------------------------------------------------------
def _unit_definitions(root, used):
    defs = SubElement(root, "UnitDefinitions")
    for u in sorted(used):
        unit = SubElement(defs, "Unit", name=u)
        SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[u].items()})


def _log_categories(root, model):
    cats = SubElement(root, "LogCategories")
    for status, name, doc in LOG_CATEGORIES:
        if status == "ST_WARNING":  # the model's own warnings
            doc = f"{doc} ({model.warnings or 'none expected'})"
        SubElement(cats, "Category", name=name, description=doc)


def _bounds(v):
    lo, hi = BOUNDS.get(v.base, (None, None))
    out = {}
    if lo is not None:
        out["min"] = repr(lo) if v.type == "Real" else str(int(lo))
    if hi is not None:
        out["max"] = repr(hi)
    if v.base == "seed":
        out.update(min="0", max="2147483647")
    return out


def _vendor(parent, model):
    """The ballbot-fmi vendor annotation: output timing and the parameter classes (read by
    scenarios/engine/fmu.py)."""
    classes = " ".join(f"{c.__module__}:{c.__qualname__}" for c in model.classes)
    SubElement(parent, "Component", outputs=model.timing, parameters=classes)


def _fmt(x):
    return repr(float(x))


def _description_root(model, fmi_version, token, **extra):
    """The fmiModelDescription element: the model's name, its token (``{attribute: value}``), then
    the attributes both versions share and the version's ``extra``."""
    return Element(
        "fmiModelDescription",
        fmiVersion=fmi_version,
        modelName=model.name,
        **token,
        description=model.description,
        author="ballbot-fmi",
        generationTool="ballbot-fmi (fmus/native)",
        variableNamingConvention="structured",
        **extra,
    )


def _co_simulation_2(root, model, sources):
    """The FMI 2 CoSimulation element: capabilities and the C files of sources/."""
    cs = SubElement(
        root,
        "CoSimulation",
        modelIdentifier=model.name,
        needsExecutionTool="false",
        canHandleVariableCommunicationStepSize=str(model.variable_step).lower(),
        canInterpolateInputs="false",
        maxOutputDerivativeOrder="0",
        canRunAsynchronuously="false",
        canBeInstantiatedOnlyOncePerProcess="false",
        canNotUseMemoryManagementFunctions="false",
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
        providesDirectionalDerivative="false",
    )
    files = SubElement(cs, "SourceFiles")
    for s in sources:
        if s.endswith(".c"):
            SubElement(files, "File", name=s)


#: FMI 2 variability and initial of each causality (an output's variability: Real or not)
_VARIABILITY_2 = {
    "parameter": dict(variability="fixed", initial="exact"),
    "calculatedParameter": dict(variability="fixed", initial="calculated"),
    "local": dict(variability="discrete"),
}
_START_2 = {"Real": _fmt, "Integer": str, "Boolean": lambda b: str(b).lower(), "String": str}


def _scalar_variable_2(parent, vr, v):
    """One FMI 2 ScalarVariable with its type element."""
    attrs = dict(name=v.name, valueReference=str(vr), description=v.description, causality=v.causality)
    if v.causality == "output":
        attrs.update(variability="continuous" if v.type == "Real" else "discrete", initial="calculated")
    else:
        attrs.update(_VARIABILITY_2.get(v.causality, dict(variability="continuous")))
    sv = SubElement(parent, "ScalarVariable", attrs)
    t = {}
    if v.causality in ("parameter", "input"):
        t["start"] = _START_2[v.type](v.start)
    if v.unit:
        t["unit"] = v.unit
    if v.causality == "parameter":
        t.update(_bounds(v))
    SubElement(sv, v.type, t)


def _model_structure_2(root, vs):
    """The FMI 2 ModelStructure: outputs without dependencies, initial unknowns on the parameters."""
    ms = SubElement(root, "ModelStructure")
    outs = [i + 1 for i, v in enumerate(vs) if v.causality == "output"]
    initial = [i + 1 for i, v in enumerate(vs) if v.causality in ("output", "calculatedParameter")]
    params = " ".join(str(i + 1) for i, v in enumerate(vs) if v.causality == "parameter")
    node = SubElement(ms, "Outputs")
    for i in outs:
        SubElement(node, "Unknown", index=str(i), dependencies="")
    node = SubElement(ms, "InitialUnknowns")
    for i in initial:
        SubElement(node, "Unknown", index=str(i), dependencies=params)


def model_description_2(model, token, sources):
    vs = model.variables
    root = _description_root(model, "2.0", {"guid": token}, numberOfEventIndicators="0")
    _co_simulation_2(root, model, sources)
    _unit_definitions(root, {v.unit for v in vs if v.unit})
    _log_categories(root, model)
    SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0", stepSize="0.001")
    _vendor(SubElement(SubElement(root, "VendorAnnotations"), "Tool", name="ballbot-fmi"), model)
    mv = SubElement(root, "ModelVariables")
    for i, v in enumerate(vs):
        _scalar_variable_2(mv, i, v)
    _model_structure_2(root, vs)
    return _xml(root)


def _variable_3(parent, vr, group):
    """One FMI 3 variable: a scalar, or the array of a group of elements (``R_b[i,j]`` -> 3x3)."""
    tag = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
    v = group[0]
    shape = _shape(group)
    doc = re.sub(r",? (component|row) \d.*$| \(\d+\)$", "", v.description)
    attrs = dict(name=v.base if shape else v.name, valueReference=str(vr), description=doc, causality=v.causality)
    if v.causality == "parameter":
        attrs.update(variability="fixed", initial="exact")
    elif v.causality == "calculatedParameter":
        attrs.update(variability="fixed", initial="calculated")
    elif v.causality in ("output", "local"):
        attrs.update(variability="continuous" if v.type == "Real" and v.causality == "output" else "discrete")
    else:
        attrs.update(variability="continuous")
    if v.causality in ("parameter", "input") and v.type != "String":
        conv = {"Real": _fmt, "Integer": str, "Boolean": lambda b: str(b).lower()}[v.type]
        attrs["start"] = " ".join(conv(x.start) for x in group)
    if v.unit:
        attrs["unit"] = v.unit
    if v.causality == "parameter" and v.type != "String":
        attrs.update(_bounds(v))
    el = SubElement(parent, tag[v.type], attrs)
    if v.type == "String":
        SubElement(el, "Start", value=str(v.start))
    for n in shape:
        SubElement(el, "Dimension", start=str(n))


def model_description_3(model, token):
    vs = model.variables
    root = _description_root(model, "3.0", {"instantiationToken": token})
    SubElement(
        root,
        "CoSimulation",
        modelIdentifier=model.name,
        canHandleVariableCommunicationStepSize=str(model.variable_step).lower(),
        canGetAndSetFMUState="true",
        canSerializeFMUState="true",
        providesDirectionalDerivatives="false",
        providesAdjointDerivatives="false",
        hasEventMode="false",
        providesIntermediateUpdate="false",
        canReturnEarlyAfterIntermediateUpdate="false",
        canBeInstantiatedOnlyOncePerProcess="false",
    )
    _unit_definitions(root, {v.unit for v in vs if v.unit})
    _log_categories(root, model)
    SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0", stepSize="0.001")
    mv = SubElement(root, "ModelVariables")
    SubElement(
        mv,
        "Float64",
        name="time",
        valueReference="0",
        causality="independent",
        variability="continuous",
        description="simulation time",
    )
    groups = fmi3_groups(vs)
    for vr, g in enumerate(groups, start=1):
        _variable_3(mv, vr, g)
    ms = SubElement(root, "ModelStructure")
    for vr, g in enumerate(groups, start=1):
        if g[0].causality == "output":
            SubElement(ms, "Output", valueReference=str(vr), dependencies="")
    for vr, g in enumerate(groups, start=1):
        if g[0].causality in ("output", "calculatedParameter"):
            SubElement(ms, "InitialUnknown", valueReference=str(vr))
    _vendor(SubElement(SubElement(root, "Annotations"), "Annotation", type="ballbot-fmi"), model)
    return _xml(root)


def build_description_3(model, sources):
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    bc = SubElement(root, "BuildConfiguration", modelIdentifier=model.name)
    fs = SubElement(bc, "SourceFileSet", language="C99", compiler="cc", compilerOptions=" ".join(CFLAGS))
    for s in sources:
        if s.endswith(".c"):
            SubElement(fs, "SourceFile", name=s)
    SubElement(fs, "PreprocessorDefinition", name="FMI_VERSION", value="3")
    SubElement(fs, "PreprocessorDefinition", name="BB_API", value="")
    SubElement(bc, "Library", name="m", description="the C maths library (libm; part of the C runtime elsewhere)")
    return _xml(root)


def _xml(root):
    indent(root, "  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


# --- documentation -------------------------------------------------------------------------------
def documentation(model, fmi_version):
    """documentation/index.html: what the FMU models, with the thesis' equations, its timing,
    errors, the parameter sets of its model parameters and every variable."""
    vs = model.variables
    rows = "\n".join(
        f"<tr><td><code>{html.escape(v.name)}</code></td><td>{v.causality}</td><td>{v.type}</td>"
        f"<td>{html.escape(v.unit or '')}</td>"
        f"<td>{html.escape(str(v.start) if v.causality in ('parameter', 'input') else '')}</td>"
        f"<td>{html.escape(v.description)}</td></tr>"
        for v in vs
    )
    names = [
        f.name
        for f in dataclasses.fields(BallbotParams)
        if isinstance(getattr(BallbotParams(), f.name), (float, tuple)) and any(v.base == f.name for v in vs)
    ]
    sets = "\n".join(
        f"<tr><td><code>{n}</code></td>"
        + "".join(f"<td>{html.escape(str(getattr(p, n)))}</td>" for p in PARAMETER_SETS.values())
        + "</tr>"
        for n in names
    )
    sets_html = (
        "<h2>Parameter sets</h2><p>The thesis' sets (Tables 5-1 and 7-1) of the model parameters; the start "
        "values are <code>table5-1-nominal</code>.</p><table><tr><th>parameter</th>"
        + "".join(f"<th>{k}</th>" for k in PARAMETER_SETS)
        + f"</tr>{sets}</table>"
        if names
        else ""
    )
    eq = "\n".join(f"<li>{html.escape(d)}: thesis {html.escape(n)}</li>" for d, n in model.equations)
    if model.timing == "continuous":
        timing = """Inputs are held over each communication step (zero-order hold); the FMU integrates with RKMK4
in equal internal steps no longer than <code>h_int</code>; rotations stay on SO(3) to rounding. Outputs after
<code>doStep(t, h)</code> are the values at t + h. Sensor noise is white, drawn per communication point from a
seeded xoshiro256** generator whose state is part of the FMU state."""
    else:
        timing = """A sampled component: <code>doStep(t, h)</code> takes the inputs at t and publishes the sample at
t, held until the next step (the vendor annotation says <code>outputs="sampled"</code>); after initialisation the
outputs are the sample at the start time."""
    plats = ", ".join(PLATFORMS[fmi_version])
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{model.name}</title>
<style>body{{font-family:sans-serif;max-width:70em;margin:2em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #bbb;padding:2px 6px;font-size:90%}}</style></head><body>
<h1>{model.name} (FMI {fmi_version}.0 co-simulation)</h1>
<p>{html.escape(model.description)}. From the MSc thesis <em>Geometric control of a ballbot</em> (C. Verdier),
built by the ballbot-fmi project. The binary is plain C: it needs no Python, no other library than the C runtime
(with libm) and no resources; the same C kernels are the project's Python library.</p>
<h2>What it models</h2><ul>{eq}</ul>
<p>{timing} Vectors are inertial unless the description says body frame;
<code>R_b[i,j]</code> is row i, column j of the body-to-inertial rotation.</p>
<h2>Errors</h2><p>Every illegal call, illegal argument, non-finite value and parameter out of its range
(and, where the model is integrated, an internal step count beyond {MAX_SUBSTEPS}) returns an error status with
a log message (category logStatusError) naming the call or variable. FMU states are plain data with a versioned
header, checked on restore.</p>
{sets_html}
<h2>Variables</h2>
<table><tr><th>name</th><th>causality</th><th>type</th><th>unit</th><th>start</th><th>description</th></tr>
{rows}</table>
<h2>Platforms and sources</h2><p>Binaries: {plats}. <code>sources/</code> holds every C file; build with any C99
compiler, e.g. <code>cc -shared -fPIC {" ".join(CFLAGS)}{" -DFMI_VERSION=3" if fmi_version == 3 else ""}
-I sources -I &lt;FMI {fmi_version} headers&gt; sources/*.c -lm -o {model.name}.so</code>.</p>
</body></html>
"""


# --- compile and package -------------------------------------------------------------------------
def fmi_headers(fmi_version):
    """Folder of the FMI headers (shipped with fmpy, the project's FMI library)."""
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / f"fmi{fmi_version}Functions.h").exists():
        raise RuntimeError(f"FMI {fmi_version} headers not found in {d}")
    return d


def compiler(target):
    """Command of the C compiler for a zig target, or the host's ``cc`` for None; run it with
    ``env=compiler_env(target)``."""
    if target is None:
        cc = shutil.which("cc") or shutil.which("gcc")
        if cc is None:
            raise RuntimeError("building the native FMUs needs a C compiler (cc or gcc)")
        return [cc]
    try:
        import ziglang  # noqa: F401
    except ImportError:
        raise RuntimeError(
            "cross-compiling the native FMUs needs the 'ziglang' package (pip install ziglang)"
        ) from None
    return [sys.executable, "-m", "ziglang", "cc", "-target", target]


_ZIG_LIB = threading.Lock()


def zig_lib_dir():
    """A copy of the ziglang package's ``lib`` folder that stays where it is: the user's cache,
    one per zig version (``~/.cache/ballbot-fmi/zig-VERSION/lib``). Zig keys the libc it builds for
    a target (MinGW for Windows: about 3 min here; macOS: about 20 s) by its lib folder, so that
    from a new venv's own folder it would build them again; from this copy, once per machine."""
    from importlib.metadata import version

    import ziglang

    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ballbot-fmi"
    d = base / f"zig-{version('ziglang')}" / "lib"
    with _ZIG_LIB:
        if not d.is_dir():
            d.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=".lib-", dir=d.parent))
            shutil.copytree(Path(ziglang.__file__).parent / "lib", tmp / "lib", symlinks=True)
            try:
                os.rename(tmp / "lib", d)  # atomic: another process's copy may be there first
            except OSError:
                if not d.is_dir():
                    raise
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    return d


def compiler_env(target):
    """The environment of :func:`compiler`'s command: zig with the lib folder of :func:`zig_lib_dir`."""
    if target is None:
        return None
    return {**os.environ, "ZIG_LIB_DIR": str(zig_lib_dir())}


def windows_libc_built():
    """Whether zig has built its MinGW libc from :func:`zig_lib_dir` on this machine (the marker
    that a Windows build leaves beside that folder)."""
    return (zig_lib_dir().parent / "windows-libc-built").exists()


class ObjectCache:
    """The compiled objects of one build, shared by its FMUs: a translation unit is compiled once
    per compiler target (and FMI version, where it mentions one) for all the FMUs whose sources
    give it the same text (its own and that of every header it names), so that the model core and
    the kernels are compiled once per target, not once per FMU, platform folder and FMI version.
    Thread-safe: a unit asked for by two threads is compiled by the first."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._locks = {}

    def object(self, src_dir, name, fmi_version, platform, target):
        """The object file of ``src_dir/name`` for ``platform`` (compiled by ``target``), compiled
        if it is not here yet."""
        key = _unit_key(Path(src_dir), name, target, fmi_version)
        with self._lock:
            lock = self._locks.setdefault(key, threading.Lock())
        obj = self.folder / f"{key}.o"
        with lock:
            if not obj.exists():
                system = _system(platform)
                cmd = (
                    compiler(target)
                    + ["-c"]
                    + (["-fPIC"] if system != "windows" else [])
                    + CFLAGS
                    + [f"-DFMI_VERSION={fmi_version}", f"-I{src_dir}", f"-I{fmi_headers(fmi_version)}"]
                    + [str(Path(src_dir) / name), "-o", str(obj.with_suffix(".tmp.o"))]
                )
                subprocess.run(
                    cmd, check=True, capture_output=True, text=True, cwd=self.folder, env=compiler_env(target)
                )
                obj.with_suffix(".tmp.o").replace(obj)
        return obj


#: a header named in a source: by #include "x.h" or as a macro's value (config.h's MODEL_HEADER)
_HEADER = re.compile(r'"([\w.]+\.h)"')
#: what makes a unit's object depend on the FMI version it is built for
_VERSIONED = re.compile(r"FMI_VERSION|fmi[23]")


def _unit_key(src_dir, name, target, fmi_version):
    """A digest of the translation unit ``name`` for the compiler ``target``: the C flags, its text
    and the text of every header of ``src_dir`` it names, transitively, and the FMI version only
    if one of them mentions it (the model core and the kernels compile alike for FMI 2 and 3)."""
    seen, todo = [], [name]
    while todo:
        n = todo.pop()
        if n in seen or not (src_dir / n).exists():  # a system or FMI header
            continue
        seen.append(n)
        todo += _HEADER.findall((src_dir / n).read_text())
    texts = {n: (src_dir / n).read_bytes() for n in sorted(seen)}
    versioned = any(_VERSIONED.search(t.decode()) for t in texts.values())
    h = hashlib.sha256(f"{target}:{fmi_version if versioned else '-'}:{' '.join(CFLAGS)}".encode())
    for n, text in texts.items():
        h.update(n.encode() + b"\0" + text + b"\0")
    return h.hexdigest()[:32]


def _system(platform):
    return "darwin" if "darwin" in platform else ("windows" if "win" in platform else "linux")  # "darwin" holds "win"


def compile_binary(src_dir, model_name, fmi_version, platform, target, out_dir, objects):
    """Compile ``src_dir/*.c`` (each unit through ``objects``, an :class:`ObjectCache`) and link
    the FMU binary for ``platform``; returns its path."""
    system = _system(platform)
    out = Path(out_dir) / platform / (model_name + EXT[system])
    out.parent.mkdir(parents=True, exist_ok=True)
    units = sorted(p.name for p in Path(src_dir).glob("*.c"))
    objs = [str(objects.object(src_dir, n, fmi_version, platform, target)) for n in units]
    cmd = (
        compiler(target)
        + ["-shared", "-s"]  # stripped: no symbol table beyond the exports (a smaller FMU to extract)
        + (["-fPIC"] if system != "windows" else [])
        + [*objs, "-o", str(out)]
        + (["-lm"] if system == "linux" else [])
    )
    subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=out.parent, env=compiler_env(target))
    if system == "windows":
        (zig_lib_dir().parent / "windows-libc-built").touch()
    for extra in out.parent.iterdir():  # zig writes import libraries and debug files beside a DLL
        if extra != out:
            extra.unlink()
    return out


def token(model, fmi_version, sources):
    """Instantiation token / GUID: a name-based UUID of everything the binary is built from."""
    h = hashlib.sha256(f"{model.name}:{fmi_version}:".encode())
    for name, text in sorted(sources.items()):
        h.update(name.encode() + b"\0" + text.encode())
    return "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"


def source_files(model, fmi_version):
    """{file name in sources/: text} before the token is known (config.h gets it afterwards): the
    model core, the kernels the model part calls, the layer, the model part, the FMI version."""
    paths = CORE_SOURCES + [p for d in model.kernels for p in sorted((ROOT / d).glob("*.[ch]"))]
    paths += LAYER_SOURCES + [HERE / f"{model.part}.h", HERE / f"{model.part}.c", HERE / f"fmi{fmi_version}.c"]
    return {p.name: p.read_text() for p in paths}


def build_native_fmu(name, fmi_version, dest, platforms=None, objects=None, report=None):
    """Build the native FMU ``name`` (a key of MODELS) as an FMI ``fmi_version`` FMU into ``dest``.

    ``objects``: the build's :class:`ObjectCache` (default: one of this FMU's own); ``report``:
    called with a line per binary built (model, FMI version, platform, seconds)."""
    model = MODELS[name]
    platforms = platforms or PLATFORMS[fmi_version]
    files = source_files(model, fmi_version)
    tokens = {v: token(model, v, {**files, "config": config_h(model, {2: "", 3: ""})}) for v in (2, 3)}
    files["config.h"] = config_h(model, tokens)
    order = sorted(n for n in files if n.endswith(".c"))
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for n, text in files.items():
            (src / n).write_text(text)
        bins = Path(tmp) / "binaries"
        objects = objects or ObjectCache(Path(tmp) / "objects")

        def binary(platform):
            t0 = time.perf_counter()
            b = compile_binary(src, name, fmi_version, platform, PLATFORMS[fmi_version][platform], bins, objects)
            if report:
                report(f"  {name} (FMI {fmi_version}) {platform}: {time.perf_counter() - t0:.1f} s")
            return b

        with ThreadPoolExecutor(max_workers=2) as pool:
            built = list(pool.map(binary, platforms))
        md = model_description_2(model, tokens[2], order) if fmi_version == 2 else model_description_3(model, tokens[3])
        fmu = dest / f"{name}.fmu"
        tmp_fmu = fmu.with_suffix(".fmu.tmp")
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", md)
            for b in built:
                z.write(b, f"binaries/{b.parent.name}/{b.name}")
            for n in sorted(files):
                z.writestr(f"sources/{n}", files[n])
            if fmi_version == 3:
                z.writestr("sources/buildDescription.xml", build_description_3(model, order))
            z.writestr("documentation/index.html", documentation(model, fmi_version))
        tmp_fmu.replace(fmu)
    return fmu


def build_native(dest, names=None, platforms=None, report=None):
    """The native FMUs (all, or those ``names``) as FMI 2 into ``dest`` and as FMI 3 into
    ``dest/fmi3``, two at a time, over one :class:`ObjectCache`; returns the paths. ``report``:
    as for :func:`build_native_fmu`."""
    jobs = [(name, v) for name in MODELS if not names or name in names for v in (2, 3)]
    with tempfile.TemporaryDirectory() as tmp:
        objects = ObjectCache(tmp)

        def build(job):
            name, v = job
            folder = Path(dest) / ("fmi3" if v == 3 else "")
            return build_native_fmu(name, v, folder, platforms and platforms.get(v), objects, report)

        with ThreadPoolExecutor(max_workers=2) as pool:
            return list(pool.map(build, jobs))
