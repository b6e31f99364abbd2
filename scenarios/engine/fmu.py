"""One FMI 2.0 co-simulation FMU instance on fmpy's FMU2Slave, addressed by variable name.

The FMU is extracted once per content hash into ``<fmu folder>/.extracted/``, so that
repeated runs reuse the same folder.
Log messages of the instance are captured in :attr:`FmuInstance.log` (and echoed to ``logging``).
"""

from __future__ import annotations

import functools
import hashlib
import io
import logging
import os
import shutil
import tempfile
import weakref
import zipfile
from ctypes import byref
from pathlib import Path
from xml.etree import ElementTree

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

__all__ = [
    "FmuInstance",
    "FMICallException",
    "STATUS",
    "description",
    "extracted_dir",
    "output_timing",
    "parameter_classes",
]

STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
#: live instances by instance name, for the log messages (see _on_log)
_INSTANCES = weakref.WeakValueDictionary()
_log = logging.getLogger("ballbot.fmu")


@functools.lru_cache(maxsize=512)
def _facts(path, version):
    """What this process knows of the FMU file ``path`` as it was at ``version`` (its inode, size,
    modification and change times: a copy that keeps the modification time still changes the
    change time): its
    content digest, model description and ballbot-fmi vendor annotation, read once per version of
    the file (a sweep's thousands of runs of the same FMUs read them once, not once a run)."""
    data = Path(path).read_bytes()
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    annotation = root.find("VendorAnnotations/Tool[@name='ballbot-fmi']/Component")
    return hashlib.sha256(data).hexdigest()[:16], read_model_description(path, validate=False), annotation


def _facts_of(path):
    path = Path(path).resolve()
    st = path.stat()
    return _facts(str(path), (st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns))


def description(path):
    """The FMU's model description (fmpy's, unvalidated), read once per version of the file."""
    return _facts_of(path)[1]


def extracted_dir(path):
    """Extract ``path`` (once per content hash) and return the folder.

    Safe with any number of processes: each extracts into a private temporary folder and
    renames it into place, which is atomic; a process that loses the race uses the winner's
    folder, so no process ever loads a library that another is still writing.
    """
    path = Path(path).resolve()
    target = path.parent / ".extracted" / f"{path.stem}-{_facts_of(path)[0]}"
    if not target.is_dir():
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=target.parent))
        extract(str(path), unzipdir=str(tmp))
        try:
            os.rename(tmp, target)
        except OSError:  # another process renamed its copy first
            shutil.rmtree(tmp, ignore_errors=True)
    return target


def _annotation(path):
    """The ``Component`` element of the FMU's ballbot-fmi vendor annotation, or None (an FMU
    from elsewhere): ``outputs`` (sampled/continuous), ``parameters`` (library classes)."""
    return _facts_of(path)[2]


def parameter_classes(path):
    """The library parameter classes an FMU of this project declares, as ``module:Class`` names
    (their ``validate()`` checks a scenario's values before a run); none for other FMUs."""
    node = _annotation(path)
    return node.get("parameters", "").split() if node is not None else []


def output_timing(path):
    """``"sampled"`` or ``"continuous"`` from the FMU's ballbot-fmi vendor annotation (default
    continuous: FMI's meaning, outputs after doStep(t, h) are values at t + h)."""
    node = _annotation(path)
    return node.get("outputs", "continuous") if node is not None else "continuous"


def _on_log(env, instance, status, category, message):
    """The process's one FMU logger: a message is filed under the live instance it names (or only
    logged, for an FMU that another fmpy user instantiated)."""
    name = instance.decode("utf-8", "replace") if instance else "?"
    text = message.decode("utf-8", "replace")
    target = _INSTANCES.get(name)
    if target is not None:
        target.log.append((STATUS[status], text))
    level = logging.WARNING if status in (1, 2) else logging.ERROR if status >= 3 else logging.DEBUG
    _log.log(level, "%s: %s", name, text)


_CALLBACKS = []


def _callbacks():
    """The callbacks every instance gets, made once per process: fmpy's logger proxy (which turns
    the FMU's printf-style message into a string) keeps a single target for the whole process, the
    last one added, so that target must live as long as the process (a closure per instance was
    freed with its instance while the proxy still called it: a crash at the next FMU message)."""
    if not _CALLBACKS:
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(_on_log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))
        except ImportError:  # pragma: no cover - fmpy without its logging proxy
            pass
        _CALLBACKS.append(cb)
    return _CALLBACKS[0]


class FmuInstance:
    """An instantiated co-simulation FMU.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Instance name (shown in log messages and errors).
    """

    def __init__(self, path, name):
        self.path = Path(path)
        self.name = name
        _INSTANCES[name] = self
        self.md = description(self.path)
        #: True if the FMU declares sampled outputs (see fmus/_slave.py), else FMI's usual meaning
        self.sampled = output_timing(self.path) == "sampled"
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.log = []
        #: set after an fmi2Fatal: FMI 2.0 allows no further call to the instance, so free() skips it
        self.fatal = False
        #: set by the master when a call failed: free() then does not call fmi2Terminate (illegal
        #: in the error state), and after initialize() succeeded only
        self.failed = False
        self.initialized = False
        self._callbacks = _callbacks()
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=str(extracted_dir(self.path)),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)
        except FMICallException:
            raise
        except Exception as e:  # fmpy raises a plain Exception when fmi2Instantiate returns NULL
            if str(e) != "Failed to instantiate model":
                raise
            raise FMICallException(function="fmi2Instantiate", status=4) from None

    def vr(self, name):
        """Value reference of a variable, or ``KeyError`` naming the FMU and variable."""
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise KeyError(f"FMU '{self.name}' ({self.path.name}) has no variable '{name}'") from None

    def set(self, values):
        """Set variables from a ``{name: value}`` mapping (Real, Integer or Boolean)."""
        by_type = {}
        for name, value in values.items():
            v = self.variables[name]
            by_type.setdefault(v.type, ([], []))
            by_type[v.type][0].append(v.valueReference)
            by_type[v.type][1].append(value)
        for typ, (vrs, vals) in by_type.items():
            if typ == "Real":
                self.slave.setReal(vrs, [float(x) for x in vals])
            elif typ == "Integer":
                self.slave.setInteger(vrs, [int(x) for x in vals])
            elif typ == "Boolean":
                self.slave.setBoolean(vrs, [bool(x) for x in vals])
            elif typ == "String":
                self.slave.setString(vrs, [str(x) for x in vals])
            else:
                raise TypeError(f"cannot set {typ} variable of FMU '{self.name}'")

    def get(self, names):
        """Values of the named variables (list, in order)."""
        return [self._get_one(n) for n in names]

    def _get_one(self, name):
        v = self.variables[name]
        if v.type == "Real":
            return self.slave.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return self.slave.getInteger([v.valueReference])[0]
        if v.type == "String":
            return self.slave.getString([v.valueReference])[0].decode("utf-8")
        return self.slave.getBoolean([v.valueReference])[0]

    def initialize(self, start_time=0.0, parameters=None, stop_time=None):
        """setupExperiment, enter initialization mode, apply ``parameters``, exit."""
        self.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.slave.enterInitializationMode()
        if parameters:
            self.set(parameters)
        self.slave.exitInitializationMode()
        self.initialized = True

    def last_error(self):
        """The last ERROR/FATAL log message of this instance, or ''."""
        for status, text in reversed(self.log):
            if status in ("ERROR", "FATAL"):
                return text
        return ""

    def free(self):
        """Terminate (if possible) and free the instance (not after fmi2Fatal, see ``fatal``)."""
        if self.fatal:
            return
        if self.initialized and not self.failed:
            try:
                self.slave.terminate()
            except FMICallException as e:
                if e.status == 4:
                    return
        self.slave.freeInstance()
