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
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .fmu import STATUS, FMICallException, FmuInstance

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


class _Stepper:
    """One component at run time: its FMU instance, output and input buffers, input plan."""

    def __init__(self, comp, inst, out_names, in_names):
        self.comp, self.inst = comp, inst
        self.out = _Port(inst, out_names)
        self.inp = _Port(inst, in_names)
        self.plan = []  # (dst array, dst indices, src array, src indices), one per source port
        self.m = comp.period_steps

        # fmpy's raw ctypes functions (argument types set by fmpy), without its per-call Python
        # wrapper: the status is checked here, as fmpy does (FMICallException above fmi2Warning)
        dll = inst.slave.dll
        self.c = inst.slave.component
        self._get_real, self._get_bool = dll.fmi2GetReal, dll.fmi2GetBoolean
        self._set_real, self._set_bool, self._do_step = dll.fmi2SetReal, dll.fmi2SetBoolean, dll.fmi2DoStep

    def read(self):
        o = self.out
        if o.real:
            status = self._get_real(self.c, o.rvr, len(o.real), o.rval)
            if status > 1:
                raise FMICallException(function="fmi2GetReal", status=status)
        if o.bool:
            status = self._get_bool(self.c, o.bvr, len(o.bool), o.bval)
            if status > 1:
                raise FMICallException(function="fmi2GetBoolean", status=status)

    def write(self):
        for dst, j, src, i in self.plan:
            dst[j] = src[i]  # numpy views of the ctypes buffers, one copy per source
        p = self.inp
        if p.real:
            status = self._set_real(self.c, p.rvr, len(p.real), p.rval)
            if status > 1:
                raise FMICallException(function="fmi2SetReal", status=status)
        if p.bool:
            status = self._set_bool(self.c, p.bvr, len(p.bool), p.bval)
            if status > 1:
                raise FMICallException(function="fmi2SetBoolean", status=status)

    def step(self, t, h):
        status = self._do_step(self.c, t, h, 1)
        if status > 1:
            raise FMICallException(function="fmi2DoStep", status=status)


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
    sample taken at t_k); one extra row may hold the state at a stop or at an error."""

    def __init__(self, sc, by_name):
        n_rec = sc.n_steps // sc.record_steps + 2
        self.rec = np.full((n_rec, len(sc.record)), np.nan)
        self.times = np.empty(n_rec)
        self.row = 0
        self.plan = [(by_name[c].inst.sampled, *by_name[c].out.buffer(v)) for c, v in sc.record]
        self.cont = np.array([j for j, p in enumerate(self.plan) if not p[0]], dtype=int)
        self.samp = np.array([j for j, p in enumerate(self.plan) if p[0]], dtype=int)
        self.cont_plan = [self.plan[j][1:] for j in self.cont]
        self.samp_plan = [self.plan[j][1:] for j in self.samp]

    def continuous(self):
        """The continuous outputs now (before the components step)."""
        return [buf[i] for buf, i in self.cont_plan]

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
    """Each destination's copy plan: one (dst array, indices, src array, indices) per source port."""
    groups = {}
    for src, sv, dc, d in sc.connections:
        dkind, j = by_name[dc].inp.index[d]
        skind, i = by_name[src].out.index[sv]
        g = groups.setdefault((dc, dkind, src, skind), ([], []))
        g[0].append(j)
        g[1].append(i)
    for (dc, dkind, src, skind), (js, is_) in groups.items():
        dport, sport = by_name[dc].inp, by_name[src].out
        by_name[dc].plan.append(
            (
                dport.rnp if dkind == "r" else dport.bnp,
                np.array(js),
                sport.rnp if skind == "r" else sport.bnp,
                np.array(is_),
            )
        )


def _exchange(steppers, where, method):
    for st in steppers:
        where.component = st.comp.name
        getattr(st, method)()


def _loop(sc, steppers, recorder, where, progress, wall0):
    """The master's steps (Gauss-Seidel or Jacobi, multirate); returns ``(status, message)``."""
    import signal

    stop_buf = (
        {st.comp.name: st for st in steppers}[sc.stop_when[0]].out.buffer(sc.stop_when[1]) if sc.stop_when else None
    )
    gauss_seidel, h, n, last = sc.algorithm == "gauss-seidel", sc.step, sc.n_steps, wall0
    cycle = math.lcm(*(st.m for st in steppers))
    schedule = [[st for st in steppers if r % st.m == 0] for r in range(cycle)]
    for k in range(n):
        where.t = t = sc.start + k * h
        where.pre = recorder.continuous()  # the continuous outputs at t_k
        active = schedule[k % cycle]
        if not gauss_seidel:
            _exchange(active, where, "write")
        for st in active:
            where.component = st.comp.name
            if gauss_seidel:
                st.write()
            st.step(t, st.m * h)
            st.read()
        if k % sc.record_steps == 0:
            recorder.take(t, where.pre)
        t_done = sc.start + (k + 1) * h
        if stop_buf is not None and stop_buf[0][stop_buf[1]]:
            recorder.final(t_done)
            return "stopped", f"stopped at t = {t_done:.6g} s: {sc.stop_when[0]}.{sc.stop_when[1]} is true"
        if STOP[0]:
            return "interrupted", f"interrupted at t = {t_done:.6g} s ({signal.Signals(STOP[0]).name})"
        if progress:
            last = _progress(sc, k + 1, n, wall0, last)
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
    """Run a validated :class:`~scenarios.scenario.Scenario`; returns a :class:`RunResult`.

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
        _exchange(steppers, where, "read")
        _exchange(steppers, where, "write")  # initial values of the inputs (outputs at t0)
        status, message = _loop(sc, steppers, recorder, where, progress, wall0)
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
