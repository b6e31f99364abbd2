"""Common base of the project's FMUs: variables held by value reference, units, ModelStructure.

pythonfmu 0.7 writes no units, no ``InitialUnknowns`` and no output ``dependencies``; this base
writes all three, so that ``fmpy.validation.validate_fmu`` passes and importers see no false
algebraic loops. Variables are declared from the library's dataclasses, whose field metadata
carries unit and description, so the FMU never restates them.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import sys
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

from plant.params import parameters_from_values

from . import _state
from .variables import UNITS, signal_start

__all__ = ["Slave", "Fmi2Status"]


#: content hashes of the library sources in use in this process: {package: {file: sha256}}
_SOURCES = {}


def _hash(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_shipped_packages(resources):
    """Refuse to run if a package this FMU ships was already imported from different sources.

    All FMUs run in the host's one Python, and a package name can be imported only once: an FMU
    whose ``plant/`` differs from the ``plant`` another FMU (or the host) already loaded would
    silently run foreign model code. Each shipped file is compared with the same file of the
    package in use; hashes are remembered, since an importer may delete the folder an FMU was
    first loaded from. Raises ``ImportError`` naming the package, the file and both places.
    """
    for pkg in Path(resources).iterdir():
        if pkg.name == "pythonfmu" or not (pkg / "__init__.py").exists():
            continue
        mod = sys.modules.get(pkg.name)
        if mod is None or getattr(mod, "__file__", None) is None:
            continue
        loaded = Path(mod.__file__).parent
        known = _SOURCES.setdefault(pkg.name, {})
        for f in sorted(pkg.glob("*.py")):
            if f.name not in known:
                source = loaded / f.name
                if not source.exists():
                    raise ImportError(
                        f"package '{pkg.name}' in use (from {loaded}) has no {f.name}, or its "
                        f"folder was removed: cannot check this FMU's copy in {pkg}"
                    )
                known[f.name] = _hash(source)
            if known[f.name] != _hash(f):
                raise ImportError(
                    f"package '{pkg.name}' shipped in {pkg} differs from the one already imported "
                    f"from {loaded} ({f.name}); rebuild the FMUs from one source tree"
                )


def _detached_copy(obj):
    """Deep copy of a library object without its ``_warn`` callback (a bound method of the FMU,
    which must neither be copied nor pickled)."""
    warn = getattr(obj, "_warn", None)
    if warn is None:
        return copy.deepcopy(obj)
    obj._warn = None
    try:
        return copy.deepcopy(obj)
    finally:
        obj._warn = warn


_VALUE_TYPES = {Real: (float,), Integer: (int,), Boolean: (bool,), String: (str,)}


def _reason(e):
    """The message of an exception for the FMU log: its text for the expected kinds (invalid
    values, overflow), with the exception's type for anything else."""
    if isinstance(e, (ValueError, TypeError, ArithmeticError)) and str(e):
        return str(e)
    return f"internal error {type(e).__name__}: {e}"


def _state_problem(slave, state):
    """Why a decoded state cannot be this FMU's (a value of the wrong type, a parameter object
    that its own ``validate()`` refuses), or ''."""
    for var, value in zip(slave.vars.values(), state["vals"], strict=False):
        ok = isinstance(value, _VALUE_TYPES[type(var)]) and not (type(var) is Integer and isinstance(value, bool))
        if type(var) is Real and isinstance(value, int) and not isinstance(value, bool):
            ok = True
        if not ok:
            return f"the state's value of '{var.name}' is {value!r}, not a {type(var).__name__}"
    seen, todo = set(), [state["component"]]
    while todo:  # every parameter object in the component must validate
        obj = todo.pop()
        if id(obj) in seen or obj is None or isinstance(obj, (int, float, str, bytes)):
            continue
        seen.add(id(obj))
        if dataclasses.is_dataclass(obj) and hasattr(obj, "validate"):
            try:
                obj.validate()
            except (ValueError, TypeError) as e:
                return f"the state holds invalid parameters: {e}"
        elif hasattr(obj, "__dict__"):
            todo.extend(vars(obj).values())
        elif isinstance(obj, (list, tuple, dict)):
            todo.extend(obj.values() if isinstance(obj, dict) else obj)
    return ""


class Slave(Fmi2Slave):
    """Base FMU: declare variables with :meth:`real`, :meth:`boolean`, :meth:`integer`,
    :meth:`dataclass_parameters`; read them back with :meth:`value` and :meth:`dataclass_value`.

    Subclasses implement :meth:`initialize` (build the library object from the parameters) and
    :meth:`step`. An exception from either (a ``ValueError`` or ``ArithmeticError`` with its
    message, anything else as an internal error) is logged with fmi2Error status and raises the
    ``fmu_error`` flag (value reference 0), which the status shim (``fmus/shim``) turns into the
    fmi2Error return value; outputs keep their last valid values.
    """

    #: sampled components (controllers, observers, sources) publish in doStep(t, h) the value for
    #: the sample at t, held over the step; continuous ones (plants) their state at t + h. Written
    #: to the model description as a vendor annotation that the master uses to time-stamp records.
    sampled = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if self.resources:
            check_shipped_packages(self.resources)
        #: the library object this FMU adapts; all of its run-time state lives there or in _vals
        self.component = None
        self._vals = []  # values by value reference
        self._units = {}
        self._real_vrs = set()
        self._settable_real = set()
        self._real_outputs = []
        self._by_name = {}
        self._parameter_classes = []
        self._add(
            Boolean,
            "fmu_error",
            False,
            Fmi2Causality.local,
            Fmi2Variability.discrete,
            None,
            "true once the FMU has reported fmi2Error (the reason is in its log)",
        )
        self._add(
            Real,
            "fmu_time",
            0.0,
            Fmi2Causality.local,
            Fmi2Variability.continuous,
            "s",
            "communication time: the start time, then the end of the last step (value reference 1; the "
            "status shim checks a restored FMU state's time against it)",
        )
        self.start_time = 0.0

    # --- life cycle ----------------------------------------------------------------------
    def initialize(self):
        """Build the component from the parameter values (called at exitInitializationMode)."""
        raise NotImplementedError

    def step(self, current_time, step_size):
        """Advance the component over one communication step."""
        raise NotImplementedError

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = self._vals[1] = float(start_time)

    def exit_initialization_mode(self):
        try:
            self.initialize()
            self._check_outputs("exitInitializationMode")
        except Exception as e:  # never to pythonfmu, which would make it fmi2Fatal
            self.error(_reason(e))

    def do_step(self, current_time, step_size):
        if self._vals[0]:
            self.error(f"doStep at t = {current_time:.6g} s after an earlier error")
        else:
            try:
                self.step(current_time, step_size)
                self._check_outputs("the step")
                self._vals[1] = current_time + step_size
            except Exception as e:
                self.error(f"{_reason(e)} (doStep at t = {current_time:.6g} s)")
        return True

    def _check_outputs(self, call):
        """``ValueError`` naming the first Real output that is not finite after ``call``: a value
        that overflows inside the library is an error there, never an fmi2OK with inf or NaN
        (every step: one pass in C over the outputs, the loop only to name the culprit)."""
        if all(map(math.isfinite, map(self._vals.__getitem__, self._real_outputs))):
            return
        for vr in self._real_outputs:
            if not math.isfinite(self._vals[vr]):
                raise ValueError(
                    f"output '{self.vars[vr].name}' is {self._vals[vr]} after {call}: an input or "
                    "parameter is beyond what the model can represent"
                )

    def warning(self, message):
        """Log ``message`` with fmi2Warning status (the library objects' ``warn`` callback)."""
        self.log(message, Fmi2Status.warning)

    # --- FMU state: everything that changes during a run (variable values, the component with
    # its integrator state, held outputs, noise generator and one-time-warning flags) ---------
    def _get_fmu_state(self):
        return {
            "identity": self.state_identity(),
            "vals": list(self._vals),
            "component": _detached_copy(self.component),
        }

    def _set_fmu_state(self, state):
        try:
            self._restore(state)
        except Exception as e:  # a state whose contents do not fit this FMU
            self.error(f"fmi2SetFMUstate: the state does not fit this FMU ({_reason(e)})")

    def _restore(self, state):
        if "invalid" in state:  # bytes that _fmu_state_from_bytes refused
            self.error(f"fmi2SetFMUstate: {state['invalid']}")
            return
        if state.get("identity") != self.state_identity():
            self.error(
                f"fmi2SetFMUstate: the state belongs to another FMU ({state.get('identity')!r}, this FMU "
                f"is {self.state_identity()!r})"
            )
            return
        if len(state.get("vals", ())) != len(self._vals):
            self.error(
                f"fmi2SetFMUstate: the state holds {len(state.get('vals', ()))} variable values, "
                f"this FMU has {len(self._vals)}"
            )
            return
        problem = _state_problem(self, state)
        if problem:
            self.error(f"fmi2SetFMUstate: {problem}")
            return
        if None not in (self.component, state["component"]) and type(state["component"]) is not type(self.component):
            self.error(
                f"fmi2SetFMUstate: the state holds a {type(state['component']).__name__}, this FMU a "
                f"{type(self.component).__name__}"
            )
            return
        self._vals[:] = state["vals"]
        component = copy.deepcopy(state["component"])  # the stored state stays reusable
        if component is not None and hasattr(component, "_warn"):
            component._warn = self.warning
        self.component = component

    def state_identity(self):
        """Who may restore a serialised state: this FMU class, its variable layout and the model
        core's version (also written to ``resources/fmi_variables.txt`` for the status shim, which
        checks serialised headers)."""
        from plant._core import lib

        layout = ";".join(f"{v.name}:{type(v).__name__}" for v in self.vars.values())
        return f"{type(self).__name__}/{hashlib.sha256(layout.encode()).hexdigest()[:16]}/core{lib.bb_version()}"

    # pythonfmu calls these two on the class, so the identity travels in the state itself
    @staticmethod
    def _fmu_state_to_bytes(state):
        return _state.to_bytes(state, state["identity"])

    @staticmethod
    def _fmu_state_from_bytes(data):
        """The state, or ``{"invalid": reason}``, which fmi2SetFMUstate reports as an error: no
        exception may reach pythonfmu, which would turn it into fmi2Fatal."""
        try:
            return _state.from_bytes(data)
        except (ValueError, TypeError, KeyError, AttributeError, RecursionError) as e:
            return {"invalid": str(e)}

    def error(self, message):
        """Log ``message`` with fmi2Error status and raise the ``fmu_error`` flag."""
        self.log(message, Fmi2Status.error)
        self._vals[0] = True

    # --- declaration ---------------------------------------------------------------------
    def _add(self, cls, name, start, causality, variability, unit, doc, initial=None):
        vr = len(self.vars)
        self._vals.append(start)
        settable = causality in (Fmi2Causality.parameter, Fmi2Causality.input)
        var = cls(
            name,
            causality=causality,
            variability=variability,
            description=doc,
            initial=initial,
            getter=lambda: self._vals[vr],
            setter=(lambda v: self._vals.__setitem__(vr, v)) if settable else None,
        )
        self.register_variable(var, nested=False)
        if unit is not None:
            self._units[vr] = unit
        if cls is Real:
            self._real_vrs.add(vr)
            if settable:
                self._settable_real.add(vr)
            if causality == Fmi2Causality.output:
                self._real_outputs.append(vr)
        self._by_name[name] = vr
        return vr

    def real(self, name, causality, unit, doc, start=0.0, variability=None):
        """Declare a Real variable; returns its value reference."""
        if unit not in UNITS:
            raise ValueError(f"unit '{unit}' of '{name}' has no UnitDefinition")
        if causality == Fmi2Causality.output:
            return self._add(
                Real,
                name,
                float(start),
                causality,
                variability or Fmi2Variability.continuous,
                unit,
                doc,
                Fmi2Initial.calculated,
            )
        if causality == Fmi2Causality.calculatedParameter:
            return self._add(
                Real, name, float(start), causality, Fmi2Variability.fixed, unit, doc, Fmi2Initial.calculated
            )
        if causality == Fmi2Causality.parameter:
            return self._add(Real, name, float(start), causality, Fmi2Variability.fixed, unit, doc, Fmi2Initial.exact)
        return self._add(Real, name, float(start), causality, variability or Fmi2Variability.continuous, unit, doc)

    def boolean(self, name, causality, doc, start=False):
        """Declare a Boolean variable (output or parameter)."""
        if causality == Fmi2Causality.output:
            return self._add(
                Boolean, name, bool(start), causality, Fmi2Variability.discrete, None, doc, Fmi2Initial.calculated
            )
        return self._add(Boolean, name, bool(start), causality, Fmi2Variability.fixed, None, doc, Fmi2Initial.exact)

    def integer(self, name, doc, start=0):
        """Declare an Integer parameter."""
        return self._add(
            Integer, name, int(start), Fmi2Causality.parameter, Fmi2Variability.fixed, None, doc, Fmi2Initial.exact
        )

    def string(self, name, doc, start=""):
        """Declare a String parameter."""
        return self._add(
            String, name, str(start), Fmi2Causality.parameter, Fmi2Variability.fixed, None, doc, Fmi2Initial.exact
        )

    def vector(self, name, n, causality, unit, doc, start=None):
        """Declare ``name[1]..name[n]`` Real variables; returns the first value reference."""
        start = [0.0] * n if start is None else list(start)
        vrs = [self.real(f"{name}[{i + 1}]", causality, unit, f"{doc} ({i + 1})", start[i]) for i in range(n)]
        return vrs[0]

    def signals(self, layout, causality, prefix=""):
        """Declare the Real variables of a :class:`plant.signals.Layout`, in its order; returns
        the first value reference. Rotation-matrix signals start at the identity (a zero matrix is
        no attitude)."""

        return [self.real(prefix + n, causality, u, d, signal_start(n)) for n, u, d in layout.scalars()][0]

    def inputs(self, first_vr, layout):
        """The inputs declared by :meth:`signals` from ``first_vr``, split by the layout into named
        arrays, or ``ValueError`` naming a non-finite one."""
        return layout.split(self.finite_inputs(first_vr, layout.size))

    def dataclass_parameters(self, instance, exclude=()):
        """Declare one parameter per field of a parameter dataclass (vectors as ``name[i]``).

        The class is named in the model description (vendor annotation), so that a scenario's
        values for it are checked before any run (scenarios/format/scenario.py) exactly as
        :meth:`dataclass_value` checks them at initialisation. An excluded field is declared by
        the FMU itself; the class then assembles it in its ``from_parameters``.
        """
        self._parameter_classes.append(f"{type(instance).__module__}:{type(instance).__qualname__}")
        for f in dataclasses.fields(instance):
            if f.name in exclude:
                continue
            v = getattr(instance, f.name)
            name, unit, doc = f.name, f.metadata["unit"], f.metadata["doc"]
            if isinstance(v, bool):
                self.boolean(name, Fmi2Causality.parameter, doc, v)
            elif isinstance(v, str):
                self.string(name, doc, v)
            elif isinstance(v, tuple):
                self.vector(name, len(v), Fmi2Causality.parameter, unit, doc, v)
            elif isinstance(v, int) and not isinstance(v, bool):
                self.integer(name, doc, v)
            else:
                self.real(name, Fmi2Causality.parameter, unit, doc, v)

    # --- access --------------------------------------------------------------------------
    def value(self, name):
        return self._vals[self._by_name[name]]

    def dataclass_value(self, cls):
        """The validated ``cls`` of the current parameter values (plant.params.parameters_from_values)."""
        values = {
            v.name: self._vals[v.value_reference] for v in self.vars.values() if v.causality == Fmi2Causality.parameter
        }
        return parameters_from_values(cls, values)

    def finite_inputs(self, first_vr, n):
        """The ``n`` Real values from ``first_vr`` on, or ``ValueError`` naming a non-finite one."""
        values = self._vals[first_vr : first_vr + n]
        for i, v in enumerate(values):
            if not math.isfinite(v):
                raise ValueError(f"input '{self.vars[first_vr + i].name}' is not finite: {v}")
        return values

    def set_outputs(self, first_vr, values):
        """Write consecutive Real outputs starting at ``first_vr`` (one slice assignment)."""
        self._vals[first_vr : first_vr + len(values)] = values

    def get_real(self, vrs):
        if not self._real_vrs.issuperset(vrs):
            bad = sorted(set(vrs) - self._real_vrs)
            raise TypeError(f"value references {bad} are not of type Real")
        vals = self._vals
        return [vals[i] for i in vrs]

    def set_real(self, vrs, values):
        if not self._settable_real.issuperset(vrs):
            bad = sorted(set(vrs) - self._settable_real)
            raise TypeError(f"value references {bad} are not settable Real variables")
        vals = self._vals
        for i, v in zip(vrs, values, strict=False):
            vals[i] = v

    # --- model description ---------------------------------------------------------------
    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        # units on variables, and their definitions
        variables = root.find("ModelVariables")
        used = set()
        for i, sv in enumerate(variables):
            if i in self._units:
                sv.find("Real").set("unit", self._units[i])
                used.add(self._units[i])
        defs = Element("UnitDefinitions")
        for u in sorted(used):
            unit = SubElement(defs, "Unit", name=u)
            SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[u].items()})
        root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)
        vendor = Element("VendorAnnotations")
        tool = SubElement(vendor, "Tool", name="ballbot-fmi")
        SubElement(
            tool,
            "Component",
            outputs="sampled" if self.sampled else "continuous",
            parameters=" ".join(self._parameter_classes),
        )
        root.insert(list(root).index(root.find("ModelVariables")), vendor)
        # ModelStructure: no output depends directly on an input; initial values depend on
        # parameters only
        root.remove(root.find("ModelStructure"))
        structure = SubElement(root, "ModelStructure")
        var_list = list(self.vars.values())
        outputs = [i + 1 for i, v in enumerate(var_list) if v.causality == Fmi2Causality.output]
        params = " ".join(str(i + 1) for i, v in enumerate(var_list) if v.causality == Fmi2Causality.parameter)
        initial = [
            i + 1
            for i, v in enumerate(var_list)
            if v.causality in (Fmi2Causality.output, Fmi2Causality.calculatedParameter)
        ]
        if outputs:
            node = SubElement(structure, "Outputs")
            for i in outputs:
                SubElement(node, "Unknown", index=str(i), dependencies="")
        if initial:
            node = SubElement(structure, "InitialUnknowns")
            for i in initial:
                SubElement(node, "Unknown", index=str(i), dependencies=params)
        return root
