"""Build step of ``pip install``: the C model core (``plant/csrc``) as a plain shared library.

The library (``plant/libballbot.so``, ``.dylib``, ``ballbot.dll``) has no Python inside; the
Python package loads it with ctypes (``plant/_core.py``). Everything else is in pyproject.toml.
"""
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

#: the one set of C flags of the model core, also used for the native FMUs (fmus/native/build.py)
CFLAGS = ["-O2", "-std=c99", "-ffp-contract=off", "-fvisibility=hidden"]


class BuildSharedLibrary(build_ext):
    """build_ext for a ctypes library: no ``PyInit_`` export, a plain platform file name."""

    def get_export_symbols(self, ext):
        return []

    def get_ext_filename(self, fullname):
        package, _, _ = fullname.rpartition(".")
        name = {"win32": "ballbot.dll", "darwin": "libballbot.dylib"}.get(sys.platform, "libballbot.so")
        return "/".join(package.split(".") + [name]) if package else name


setup(ext_modules=[Extension("plant.libballbot", sources=["plant/csrc/ballbot_model.c", "plant/csrc/ballbot_sensors.c"],
                             include_dirs=["plant/csrc"], extra_compile_args=CFLAGS,
                             libraries=[] if sys.platform == "win32" else ["m"])],
      cmdclass={"build_ext": BuildSharedLibrary})
