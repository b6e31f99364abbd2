"""Code hygiene. Every project C source: no warning of the host compiler under ``-Wall -Wextra
-Wshadow`` (as errors), with the include folders and flags of the builds that compile it, and no
C function longer than 80 lines (from its signature to its closing brace). Every Python function:
radon's cyclomatic complexity grade C or better (at most 20), as pyproject.toml promises."""

import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor

import pytest

from fmus.native.build import CFLAGS, HERE, MODELS, ROOT, config_h, fmi_headers, source_files

WARNINGS = ["-Wall", "-Wextra", "-Wshadow", "-Werror", "-fsyntax-only"]
#: the kernels of the model library (setup.py): compiled together, each folder on the include path
KERNELS = ["plant/csrc", "controller/csrc", "observer/csrc", "scenarios/engine/csrc"]
#: C files built on their own (their builds use no project flags): the FMI status shim and the examples
STANDALONE = [
    "fmus/shim/fmi2_status_shim.c",
    *sorted(f"docs/examples/{p.name}" for p in (ROOT / "docs/examples").glob("*.c")),
]
#: every project C file (the FMUs' from fmus/native)
C_FILES = sorted(
    [p for d in KERNELS for p in (ROOT / d).glob("*.c")] + list(HERE.glob("*.c")) + [ROOT / s for s in STANDALONE]
)
MAX_LINES = 80

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="needs the host C compiler")


def _compile(args):
    """``(file, compiler output)`` of one -fsyntax-only compile, output empty when clean."""
    name, cmd = args
    r = subprocess.run(["cc", *cmd], capture_output=True, text=True)
    return name, (r.stderr + r.stdout).strip() if r.returncode else ""


def _native_jobs(tmp_path):
    """Each native FMU's C files as its build compiles them: its sources and config.h in one
    folder, once per FMI version (a model part once, with the first model that uses it)."""
    jobs, seen = [], set()
    for name, model in MODELS.items():
        for v in (2, 3):
            files = source_files(model, v)
            own = {n for n in files if n.endswith(".c") and (HERE / n).exists()} - seen
            if not own:
                continue
            seen |= own
            src = tmp_path / f"{name}-{v}"
            src.mkdir()
            for n, text in {**files, "config.h": config_h(model, {2: "", 3: ""})}.items():
                (src / n).write_text(text)
            flags = [*CFLAGS, *WARNINGS, f"-DFMI_VERSION={v}", f"-I{src}", f"-I{fmi_headers(v)}"]
            jobs += [(f"fmus/native/{n} ({name}, FMI {v})", [*flags, str(src / n)]) for n in sorted(own)]
    return jobs


@needs_cc
def test_every_c_file_compiles_without_warnings(tmp_path):
    kernel_flags = [*CFLAGS, *WARNINGS, *(f"-I{ROOT / d}" for d in KERNELS)]
    jobs = [
        (str(p.relative_to(ROOT)), [*kernel_flags, str(p)]) for d in KERNELS for p in sorted((ROOT / d).glob("*.c"))
    ]
    jobs += [(s, [*WARNINGS, str(ROOT / s)]) for s in STANDALONE]
    jobs += _native_jobs(tmp_path)
    assert {name.split(" ")[0] for name, _ in jobs} == {str(p.relative_to(ROOT)) for p in C_FILES}
    with ThreadPoolExecutor(max_workers=2) as pool:
        failed = [f"{name}:\n{out}" for name, out in pool.map(_compile, jobs) if out]
    assert not failed, "\n\n".join(failed)


# --- function length --------------------------------------------------------------------------
_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_LITERAL = re.compile(r'"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'')
#: a function definition's head: a name, its parameter list and the opening brace, at file scope
_HEAD = re.compile(r"\b([A-Za-z_]\w*)\s*\(([^;{}()]|\([^;{}()]*\))*\)\s*\{")


def _blank(m):
    """The text of a comment or literal with everything but its newlines blanked (lines kept)."""
    return re.sub(r"[^\n]", " ", m.group(0))


def function_lengths(text):
    """``{name: lines}`` of every C function defined in ``text``: from the line of its name (the
    signature) to the line of its closing brace, both counted. Comments, string literals and
    preprocessor lines are ignored; a block at file scope that is not a function (a struct or
    array initialiser) is skipped."""
    text = _LITERAL.sub(_blank, _COMMENT.sub(_blank, text))
    text = re.sub(r"(?m)^[ \t]*#(?:[^\n]*\\\n)*[^\n]*", _blank, text)
    out, pos = {}, 0
    while True:
        brace = text.find("{", pos)
        if brace < 0:
            return out
        depth, end = 0, brace
        for end in range(brace, len(text)):
            depth += {"{": 1, "}": -1}.get(text[end], 0)
            if depth == 0:
                break
        head = text[max(text.rfind(";", 0, brace), text.rfind("}", 0, brace)) + 1 : brace + 1]
        m = _HEAD.search(head)
        if (
            m
            and not re.match(r"\s*(if|for|while|switch|return|sizeof)\b", m.group(1))
            and "=" not in head.split("(")[0]
        ):
            start = brace - len(head) + m.start(1)
            out[m.group(1)] = text.count("\n", start, end) + 1
        pos = end + 1


def test_the_scanner_measures_functions():
    text = (ROOT / "plant/csrc/matn.h").read_text()
    lengths = function_lengths(text)
    # symmetrize: its signature line, the body's two loop lines and the closing brace
    assert lengths["symmetrize"] == 5
    assert {"hat", "mul3t", "mul3", "mul", "cholesky", "chol_solve", "symmetrize"} <= set(lengths)
    sample = 'static const int T[] = {1, 2};\nint f(int a,\n      int b)\n{\n    /* } */ return a + "}"[0];\n}\n'
    assert function_lengths(sample) == {"f": 5}


def test_no_c_function_is_longer_than_80_lines():
    headers = [p for d in [*KERNELS, "fmus/native"] for p in (ROOT / d).glob("*.h")]
    lengths = {
        f"{p.relative_to(ROOT)}:{name}": n
        for p in C_FILES + headers
        for name, n in function_lengths(p.read_text()).items()
    }
    assert len(lengths) > 100  # the scanner finds the project's functions
    long = {k: n for k, n in lengths.items() if n > MAX_LINES}
    assert not long, f"C functions over {MAX_LINES} lines: {long}"


@needs_cc
def test_the_compile_check_reports_a_warning(tmp_path):
    src = tmp_path / "unused.c"
    src.write_text("int f(int a)\n{\n    return 0;\n}\n")
    name, out = _compile(("unused.c", [*CFLAGS, *WARNINGS, str(src)]))
    assert "unused parameter" in out


#: radon's grade C ends here (D: 21-30)
MAX_COMPLEXITY = 20


def python_files():
    """The project's Python files (not the venv or build folders)."""
    skip = {".venv", "build", "results", ".git"}
    return sorted(p for p in ROOT.rglob("*.py") if not skip & set(p.relative_to(ROOT).parts))


def too_complex(text, name):
    """``["file:line function (complexity)"]`` of the blocks of ``text`` above MAX_COMPLEXITY."""
    from radon.complexity import cc_visit

    return [f"{name}:{b.lineno} {b.fullname} ({b.complexity})" for b in cc_visit(text) if b.complexity > MAX_COMPLEXITY]


def test_no_python_function_is_worse_than_radon_grade_c():
    files = python_files()
    assert len(files) > 100 and ROOT / "scenarios" / "engine" / "master.py" in files
    worst = [w for p in files for w in too_complex(p.read_text(), p.relative_to(ROOT))]
    assert not worst, worst


def test_the_complexity_check_finds_a_function_of_grade_d():
    branches = "".join(f"    if x == {i}:\n        return {i}\n" for i in range(MAX_COMPLEXITY))
    assert too_complex(f"def f(x):\n{branches}    return -1\n", "case") == ["case:1 f (21)"]
    assert too_complex(f"def f(x):\n{branches[: branches.rindex('    if')]}    return -1\n", "case") == []
