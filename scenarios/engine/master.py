r"""The co-simulation master: fixed-step Gauss–Seidel (or Jacobi) over FMI 2.0 co-simulation FMUs.

Semantics (see README, "Master semantics"):

- the grid is :math:`t_k = t_0 + k h`, computed from ``k`` (never accumulated);
- before the first step every connected input gets its source's output at :math:`t_0`;
- Gauss–Seidel: at macro step ``k`` the components are stepped in the scenario's order; just
  before its ``doStep(t_k, h)`` a component's inputs are set from the latest outputs of their
  sources: outputs after this macro step for sources earlier in the order, outputs at
  :math:`t_k` for the others. Sampled components (controllers, observers, sources) publish in
  ``doStep(t_k)`` the value they computed from their inputs at :math:`t_k` and hold it over the
  step, so the order *sources, observer, controller, plant* is a zero-order-hold digital loop with
  no extra delay. Jacobi: every input is set from the outputs at :math:`t_k` first;
- a component with ``period = m h`` is stepped only at ``k % m == 0`` (``doStep(t_k, m h)``) and
  its outputs are held in between;
- a recorded row at :math:`t_k` holds every signal's value *at* :math:`t_k`: a continuous
  component's outputs before its step, a sampled component's (declared in the FMU's
  ``ballbot-fmi`` vendor annotation) after it. The last row is therefore at the last step's
  start, ``stop - h``: a sample at the stop time itself would need a step beyond it. A run
  ended by ``stop_when`` adds the row where the condition became true (sampled outputs held);
- an error or discard from any FMU ends the run; the message names the component, the time and
  the status, and the results up to the last completed step are kept.
"""

from __future__ import annotations

import ctypes
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from plant._core import lib as _lib
from scenarios.engine.fmu import STATUS, FMICallException, FmuInstance

#: set to a signal number by :func:`request_stop` (the CLI's SIGINT/SIGTERM handler): the run ends
#: after the step in progress, with the samples so far. A flag and not an exception, so that
#: the interrupt never lands inside an FMU's own Python code.
STOP = [0]


def request_stop(signum, frame=None):
    """Signal handler: end the current run after its step (and the CLI's batch after it); the
    first signal is the one reported."""
    STOP[0] = STOP[0] or signum


__all__ = ["run", "RunResult"]


@dataclass
class RunResult:
    """Recorded signals of a run: ``t`` (s) and ``data[name]`` arrays, with units."""

    scenario: object
    t: np.ndarray
    data: dict
    units: dict
    status: str = "ok"  # ok | stopped | error
    message: str = ""
    wall_time: float = 0.0
    logs: dict = field(default_factory=dict)

    def expand(self, ref):
        """Column names of ``comp.var`` (a vector name gives all its elements)."""
        if ref in self.data:
            return [ref]
        return [n for n in self.data if n.startswith(ref + "[")]


class _Port:
    """Preallocated ctypes buffers for the Real and Boolean variables one component exchanges."""

    def __init__(self, inst, names):
        self.real = [n for n in names if inst.variables[n].type == "Real"]
        self.bool = [n for n in names if inst.variables[n].type != "Real"]
        self.index = {n: ("r", i) for i, n in enumerate(self.real)} | {n: ("b", i) for i, n in enumerate(self.bool)}
        self.rvr = (ctypes.c_uint * len(self.real))(*[inst.vr(n) for n in self.real])
        self.rval = (ctypes.c_double * len(self.real))()
        self.bvr = (ctypes.c_uint * len(self.bool))(*[inst.vr(n) for n in self.bool])
        self.bval = (ctypes.c_int * len(self.bool))()
        self.rnp = np.ctypeslib.as_array(self.rval) if self.real else np.zeros(0)
        self.bnp = np.ctypeslib.as_array(self.bval) if self.bool else np.zeros(0, dtype=np.int32)

    def buffer(self, name):
        kind, i = self.index[name]
        return (self.rval if kind == "r" else self.bval), i


class _CStepper(ctypes.Structure):
    """``bb_stepper`` of scenarios/engine/csrc/master_steps.c."""

    _fields_ = [
        ("c", ctypes.c_void_p),
        *((f, ctypes.c_void_p) for f in ("get_real", "get_bool", "set_real", "set_bool", "do_step")),
        *((f, ctypes.c_void_p) for f in ("out_rvr", "out_bvr", "in_rvr", "in_bvr", "out_r", "in_r", "out_b", "in_b")),
        *((f, ctypes.c_int32) for f in ("n_out_r", "n_out_b", "n_in_r", "n_in_b")),
        ("copies", ctypes.c_void_p),
        ("n_copies", ctypes.c_int32),
        ("period", ctypes.c_int32),
    ]


class _CFailure(ctypes.Structure):
    """``bb_step_failure``: the component, the call and its status."""

    _fields_ = [("component", ctypes.c_int32), ("call", ctypes.c_int32), ("status", ctypes.c_int32)]


class _CWatch(ctypes.Structure):
    """``bb_watch``: what the C loop watches (continuous outputs before a step, the stop flag) and
    records (a row every ``every`` steps into the recorder's arrays)."""

    _fields_ = [
        ("pre_src", ctypes.c_void_p),
        ("pre_kind", ctypes.c_void_p),
        ("pre_col", ctypes.c_void_p),
        ("n_pre", ctypes.c_int32),
        ("pre", ctypes.c_void_p),
        ("stop", ctypes.c_void_p),
        ("stop_kind", ctypes.c_int32),
        ("samp_src", ctypes.c_void_p),
        ("samp_kind", ctypes.c_void_p),
        ("samp_col", ctypes.c_void_p),
        ("n_samp", ctypes.c_int32),
        ("n_cols", ctypes.c_int32),
        ("every", ctypes.c_int64),
        ("row", ctypes.c_int64),
        ("max_rows", ctypes.c_int64),
        ("rows", ctypes.c_void_p),
        ("times", ctypes.c_void_p),
    ]


#: the calls of bb_step_failure.call
_CALLS = ("fmi2SetReal", "fmi2SetBoolean", "fmi2DoStep", "fmi2GetReal", "fmi2GetBoolean")
_STEPS_FAILED, _STEPS_STOPPED, _STEPS_FULL = 1, 2, 3
_lib.bb_master_steps.restype = ctypes.c_int
_lib.bb_master_steps.argtypes = [ctypes.c_void_p, ctypes.c_int32, ctypes.c_int32, ctypes.c_int64, ctypes.c_int64]
_lib.bb_master_steps.argtypes += [ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
_lib.bb_master_exchange.restype = ctypes.c_int
_lib.bb_master_exchange.argtypes = [ctypes.c_void_p, ctypes.c_int32, ctypes.c_int32, ctypes.c_void_p]
#: the wall time one call of the C loop aims at: progress and signals are seen between calls
_CALL_SECONDS = 0.1


class _Stepper:
    """One component at run time: its FMU instance, output and input buffers, input plan
    (``(dst kind, dst index, src component, src kind, src index)`` per connected input)."""

    def __init__(self, comp, inst, out_names, in_names):
        self.comp, self.inst = comp, inst
        self.out = _Port(inst, out_names)
        self.inp = _Port(inst, in_names)
        self.plan = []
        self.m = comp.period_steps

    def c_struct(self, index_of):
        """The ``bb_stepper`` of this component (``index_of``: component name -> its position):
        fmpy's raw fmi2 functions, without its per-call Python wrapper."""
        dll, o, p = self.inst.slave.dll, self.out, self.inp
        fn = lambda name: ctypes.cast(getattr(dll, name), ctypes.c_void_p).value  # noqa: E731
        addr = lambda a: ctypes.addressof(a) if len(a) else None  # noqa: E731
        flat = [x for dk, j, src, sk, i in self.plan for x in (dk, j, index_of[src], sk, i)]
        self._copies = (ctypes.c_int32 * len(flat))(*flat)  # kept alive with the stepper
        return _CStepper(
            self.inst.slave.component,
            *map(fn, ("fmi2GetReal", "fmi2GetBoolean", "fmi2SetReal", "fmi2SetBoolean", "fmi2DoStep")),
            *map(addr, (o.rvr, o.bvr, p.rvr, p.bvr, o.rval, p.rval, o.bval, p.bval)),
            len(o.real),
            len(o.bool),
            len(p.real),
            len(p.bool),
            addr(self._copies),
            len(self.plan),
            self.m,
        )


def _progress(scenario, k, n, t0_wall, last):
    now = time.perf_counter()
    if now - last < 1.0 and k < n:
        return last
    frac = k / n
    sim = k * scenario.step
    rtf = sim / max(now - t0_wall, 1e-9)
    end = "\n" if k >= n else ("\r" if sys.stderr.isatty() else "\n")
    print(
        f"  {scenario.name}: {100 * frac:5.1f} %  t = {scenario.start + sim:8.3f} s  ({rtf:5.1f}x real time)",
        end=end,
        file=sys.stderr,
        flush=True,
    )
    return now


class _Recorder:
    """The recorded samples of one run. A row at t_k holds the continuous components' outputs
    before their step (the values at t_k) and the sampled components' outputs after theirs (the
    sample taken at t_k); the C loop writes the rows of the steps, :meth:`take` and :meth:`final`
    the one extra row that may hold the state at an error or at a stop."""

    def __init__(self, sc, by_name):
        n_rec = sc.n_steps // sc.record_steps + 2
        self.rec = np.full((n_rec, len(sc.record)), np.nan)
        self.times = np.empty(n_rec)
        self.row = 0
        self.every = sc.record_steps
        self.plan = [(by_name[c].inst.sampled, *by_name[c].out.buffer(v)) for c, v in sc.record]
        self.cont = np.array([j for j, p in enumerate(self.plan) if not p[0]], dtype=np.int32)
        self.samp = np.array([j for j, p in enumerate(self.plan) if p[0]], dtype=np.int32)
        self.cont_plan = [self.plan[j][1:] for j in self.cont]
        self.samp_plan = [self.plan[j][1:] for j in self.samp]

    def take(self, t, pre):
        """A row at ``t``: ``pre`` for the continuous outputs, the sampled ones as they are now."""
        self.times[self.row] = t
        self.rec[self.row, self.cont] = pre
        self.rec[self.row, self.samp] = [buf[i] for buf, i in self.samp_plan]
        self.row += 1

    def final(self, t):
        """A row at ``t`` of every output as it is now (the state that met a stop condition)."""
        self.times[self.row] = t
        self.rec[self.row] = [buf[i] for _, buf, i in self.plan]
        self.row += 1


class _Where:
    """Where a run is, for the message of a failure: phase, component and time."""

    def __init__(self, t):
        self.phase, self.component, self.t = "instantiation", None, t
        self.pre = None  # the continuous outputs at the start of the step in progress


def _needed(sc):
    """Per component, the outputs the run reads: connected, recorded or the stop condition."""
    needed = {name: set() for name in sc.components}
    for src, sv, _, _ in sc.connections:
        needed[src].add(sv)
    for comp, var in sc.record:
        needed[comp].add(var)
    if sc.stop_when:
        needed[sc.stop_when[0]].add(sc.stop_when[1])
    return needed


def _instantiate(sc, where, steppers):
    """Instantiate and initialise every component in stepping order, appending to ``steppers``."""
    needed = _needed(sc)
    for name, comp in sc.components.items():
        where.component = name
        inst = FmuInstance(comp.fmu, name)
        inputs = [d for _, _, dc, d in sc.connections if dc == name]
        steppers.append(_Stepper(comp, inst, sorted(needed[name], key=list(comp.variables).index), inputs))
        where.phase = "initialisation"
        inst.initialize(sc.start, {**comp.parameters, **comp.inputs}, sc.stop)
        where.phase = "instantiation"


def _wire(sc, by_name):
    """Each destination's input plan: ``(dst kind, dst index, source, src kind, src index)`` per
    connected input scalar (kind 0 a Real, 1 a Boolean buffer)."""
    for src, sv, dc, d in sc.connections:
        dkind, j = by_name[dc].inp.index[d]
        skind, i = by_name[src].out.index[sv]
        by_name[dc].plan.append((int(dkind != "r"), j, by_name[src], int(skind != "r"), i))


def _addresses(plan):
    """The addresses and kinds (0 a double, 1 an int32) of the ``(buffer, index)`` pairs of ``plan``."""
    size = {ctypes.c_double: 8, ctypes.c_int: 4}
    src = (ctypes.c_void_p * len(plan))(*(ctypes.addressof(buf) + i * size[buf._type_] for buf, i in plan))
    kind = (ctypes.c_int32 * len(plan))(*(int(buf._type_ is not ctypes.c_double) for buf, _ in plan))
    return src, kind


class _Steps:
    """The run's steppers as the C loop's arrays (scenarios/engine/csrc/master_steps.c) and what it
    watches and records (``bb_watch``): the recorder's continuous outputs as its pre-step capture,
    its sampled outputs, its arrays, the stop condition's flag."""

    def __init__(self, sc, steppers, recorder):
        index_of = {st: i for i, st in enumerate(steppers)}
        self.steppers, self.recorder = steppers, recorder
        self.array = (_CStepper * len(steppers))(*(st.c_struct(index_of) for st in steppers))
        self.pre_src, self.pre_kind = _addresses(recorder.cont_plan)
        self.samp_src, self.samp_kind = _addresses(recorder.samp_plan)
        self.pre = (ctypes.c_double * len(recorder.cont_plan))()
        stop = (
            [{st.comp.name: st for st in steppers}[sc.stop_when[0]].out.buffer(sc.stop_when[1])] if sc.stop_when else []
        )
        self.stop_src, stop_kind = _addresses(stop)
        r = recorder
        self.watch = _CWatch(
            ctypes.addressof(self.pre_src), ctypes.addressof(self.pre_kind), r.cont.ctypes.data, len(r.cont),
            ctypes.addressof(self.pre), self.stop_src[0] if stop else None, stop_kind[0] if stop else 0,
            ctypes.addressof(self.samp_src), ctypes.addressof(self.samp_kind), r.samp.ctypes.data, len(r.samp),
            r.rec.shape[1], r.every, 0, r.rec.shape[0], r.rec.ctypes.data, r.times.ctypes.data,
        )  # fmt: skip
        self.gauss_seidel = int(sc.algorithm == "gauss-seidel")
        self.done, self.failure = ctypes.c_int64(), _CFailure()
        self._args = (self.array, len(steppers), self.gauss_seidel)
        self._out = (ctypes.byref(self.watch), ctypes.byref(self.done), ctypes.byref(self.failure))

    def run(self, k0, count, start, h, where):
        """Steps k0 .. k0 + count - 1 and their rows; returns ``(steps done, stopped)`` or raises
        the FMI error of the component that failed (``where`` then names it, its step's time and
        continuous outputs)."""
        code = _lib.bb_master_steps(*self._args, k0, count, start, h, *self._out)
        done = self.done.value
        self.recorder.row = self.watch.row
        if code == _STEPS_FAILED:
            where.t, where.pre = start + (k0 + done) * h, list(self.pre)
            self._fail(where)
        if code == _STEPS_FULL:
            raise RuntimeError(f"the recorder's {self.watch.max_rows} rows are full at step {k0 + done}")
        return done, code == _STEPS_STOPPED

    def exchange(self, write, where):
        """Before the first step: every component's outputs read (its values after initialisation),
        or (``write``) every component's inputs set from them; raises as :meth:`run`."""
        if _lib.bb_master_exchange(*self._args[:2], int(write), ctypes.byref(self.failure)) == _STEPS_FAILED:
            self._fail(where)

    def _fail(self, where):
        f = self.failure
        where.component = self.steppers[f.component].comp.name
        raise FMICallException(function=_CALLS[f.call], status=f.status)


def _loop(sc, steps, recorder, where, progress, wall0):
    """The master's steps (Gauss-Seidel or Jacobi, multirate) and their rows in C, in calls of
    about _CALL_SECONDS each (progress and signals are seen between them); returns
    ``(status, message)``."""
    import signal

    h, n, last = sc.step, sc.n_steps, wall0
    k, count = 0, 16
    while k < n:
        where.t = sc.start + k * h
        t_call = time.perf_counter()
        done, stopped = steps.run(k, min(count, n - k), sc.start, h, where)
        k += done
        t_done = sc.start + k * h
        if stopped:
            recorder.final(t_done)
            return "stopped", f"stopped at t = {t_done:.6g} s: {sc.stop_when[0]}.{sc.stop_when[1]} is true"
        if STOP[0]:
            return "interrupted", f"interrupted at t = {t_done:.6g} s ({signal.Signals(STOP[0]).name})"
        if progress:
            last = _progress(sc, k, n, wall0, last)
        spent = time.perf_counter() - t_call
        count = max(1, min(4 * count, int(done * _CALL_SECONDS / spent) if spent > 0 else 4 * count))
    return "ok", ""


def _failure(e, where, steppers):
    """The message of a run that an FMU (or loading one) ended, naming component, phase and time."""
    inst = next((s.inst for s in steppers if s.comp.name == where.component), None)
    if inst is not None:
        inst.failed = True
        if getattr(e, "status", None) == 4:
            inst.fatal = True
    detail = inst.last_error() if inst else ""
    status_code = getattr(e, "status", None) if isinstance(e, FMICallException) else None
    code = (
        STATUS[status_code]
        if isinstance(status_code, int) and status_code < len(STATUS)
        else f"{type(e).__name__}: {e}"
    )
    head = f"component '{where.component}'"
    if isinstance(e, FMICallException):
        return f"{head} returned {code} in {where.phase} at t = {where.t:.6g} s" + (
            f": {detail}" if detail else f" ({e})"
        )
    return f"{head} failed in {where.phase} at t = {where.t:.6g} s: {code}"


def run(scenario, progress=False):
    """Run a validated :class:`~scenarios.format.scenario.Scenario`; returns a :class:`RunResult`.

    Never raises for an FMU failure: the result then has ``status = "error"`` and a message
    naming the component, the time and the FMI status, with the samples recorded so far. After
    :func:`request_stop` the run ends with ``status = "interrupted"``, the samples kept likewise.
    """
    sc = scenario
    steppers, logs, recorder = [], {}, None
    where = _Where(sc.start)
    wall0 = time.perf_counter()
    try:
        _instantiate(sc, where, steppers)
        by_name = {st.comp.name: st for st in steppers}
        _wire(sc, by_name)
        recorder = _Recorder(sc, by_name)
        where.phase = "step"
        steps = _Steps(sc, steppers, recorder)
        steps.exchange(False, where)
        steps.exchange(True, where)  # initial values of the inputs (outputs at t0)
        status, message = _loop(sc, steps, recorder, where, progress, wall0)
    except Exception as e:  # an FMU that cannot even be loaded (no binary ...) included
        status, message = "error", _failure(e, where, steppers)
        if where.phase == "step" and where.pre is not None:
            recorder.take(where.t, where.pre)  # the values at the failing step's start time
    finally:
        for st in steppers:
            logs[st.comp.name] = list(st.inst.log)
            st.inst.free()
    if progress and status != "ok":
        print(f"  {sc.name}: {message}", file=sys.stderr)
    names = [f"{c}.{v}" for c, v in sc.record]
    row = recorder.row if recorder else 0
    times = recorder.times if recorder else np.empty(0)
    data = {name: (recorder.rec[:row, j] if recorder else np.empty(0)) for j, name in enumerate(names)}
    return RunResult(
        scenario=sc,
        t=times[:row],
        data=data,
        units={name: sc.unit(name) for name in names},
        status=status,
        message=message,
        wall_time=time.perf_counter() - wall0,
        logs=logs,
    )
