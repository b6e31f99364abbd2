"""Build step of ``pip install``: the C model core (``plant/csrc``) as a plain shared library.

The library (``plant/libballbot.so``, ``.dylib``, ``ballbot.dll``) has no Python inside; the
Python package loads it with ctypes (``plant/_core.py``). Everything else is in pyproject.toml.
"""

import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

#: the one set of C flags of the model core, also used for the native FMUs (fmus/native/build.py)
CFLAGS = (Path(__file__).parent / "plant" / "csrc" / "cflags.txt").read_text().split()


class BuildSharedLibrary(build_ext):
    """build_ext for a ctypes library: no ``PyInit_`` export, a plain platform file name."""

    def get_export_symbols(self, ext):
        return []

    def get_ext_filename(self, fullname):
        package, _, _ = fullname.rpartition(".")
        name = {"win32": "ballbot.dll", "darwin": "libballbot.dylib"}.get(sys.platform, "libballbot.so")
        return "/".join(package.split(".") + [name]) if package else name


#: the model core, the control and observer kernels that use it and the master's stepping loop, in one library
KERNELS = ["plant/csrc", "controller/csrc", "observer/csrc", "scenarios/engine/csrc"]
SOURCES = [f"{d}/{f.name}" for d in KERNELS for f in sorted(Path(__file__).parent.joinpath(d).glob("*.c"))]

setup(
    ext_modules=[
        Extension(
            "plant.libballbot",
            sources=SOURCES,
            include_dirs=KERNELS,
            extra_compile_args=CFLAGS,
            libraries=[] if sys.platform == "win32" else ["m"],
        )
    ],
    cmdclass={"build_ext": BuildSharedLibrary},
)
