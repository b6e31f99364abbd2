"""Scenario files (TOML): components, connections, step, stop time, records, metrics, expectations.

A scenario is validated completely before anything runs; every problem raises
:class:`ScenarioError` naming the file, the line (where it can be found) and the key. The format
is documented in the README (section "Scenario files").
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import tomllib

from plant.params import PARAMETER_SETS
from scenarios.engine.fmu import description, parameter_classes

__all__ = ["Scenario", "Component", "ScenarioError", "load_scenario", "scenario_files", "SCENARIO_DIR"]

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "catalogue"
TOP_KEYS = {
    "description",
    "thesis",
    "step",
    "start",
    "stop",
    "algorithm",
    "stop_when",
    "record",
    "record_step",
    "components",
    "connections",
    "metrics",
    "expect",
    "figures",
}
COMPONENT_KEYS = {"fmu", "parameters", "parameter_set", "inputs", "period"}
#: the most memory the recorded samples of one run may take
MAX_RECORD_BYTES = 2 * 2**30
ALGORITHMS = ("gauss-seidel", "jacobi")


class ScenarioError(ValueError):
    """A scenario that cannot run, with the file, line and key at fault in its message."""


@dataclass
class Component:
    """One FMU instance of a scenario."""

    name: str
    fmu: Path
    variables: dict  # name -> fmpy ModelVariable
    parameters: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)  # constant input values
    period_steps: int = 1  # steps of the master per own step (multirate)
    parameter_files: list = field(default_factory=list)  # the parameter-set files read, in order


@dataclass
class Scenario:
    """A validated scenario, ready for :func:`scenarios.engine.master.run`."""

    name: str
    path: Path
    description: str
    thesis: str
    step: float
    start: float
    stop: float
    algorithm: str
    components: dict  # name -> Component, in stepping order
    connections: list  # (src comp, src var, dst comp, dst var), expanded
    record: list  # (comp, var), expanded
    record_steps: int
    stop_when: tuple | None
    metrics: dict
    expect: dict
    figures: list
    overrides: dict = field(default_factory=dict)  # values given on the command line (--set, --stop)

    def unit(self, ref):
        """Unit of the signal ``comp.var`` (of its first element for a vector): "1" for a Real
        without one, "bool" for a Boolean."""
        comp, _, var = ref.partition(".")
        variables = self.components[comp].variables
        v = variables[_expand(variables, var)[0]]
        return (v.unit or "1") if v.type == "Real" else "bool"

    @property
    def n_steps(self):
        return int(round((self.stop - self.start) / self.step))


def read_text(path):
    """The UTF-8 text of a scenario or sweep file, or ``ScenarioError`` naming the file."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte {e.start}: {e.reason})") from None
    except OSError as e:
        raise ScenarioError(f"{path}: cannot be read ({e.strerror or e})") from None


def spec_file(name, folder, what):
    """The file of ``name``: a ``.toml`` path, or a shipped ``folder/NAME.toml`` (``what``:
    "scenario", "sweep", "tune spec", in the errors, with the close names)."""
    p = Path(name)
    if p.suffix == ".toml":
        if not p.is_file():
            raise ScenarioError(f"no {what} file {p.resolve()}")
        return p
    candidate = Path(folder) / f"{name}.toml"
    if not candidate.is_file():
        known = [f.stem for f in scenario_files(folder)]
        close = difflib.get_close_matches(str(name), known, n=3)
        hint = f"; did you mean {' or '.join(close)}?" if close else f" (known: {', '.join(known)})"
        raise ScenarioError(f"unknown {what} '{name}' in {folder}{hint}")
    return candidate


def read_table(path, keys):
    """The TOML table of a sweep or tune spec, every top-level key among ``keys``."""
    try:
        data = tomllib.loads(read_text(path))
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    for key in data:
        if key not in keys:
            raise ScenarioError(f"{path}: [{key}] unknown key '{key}' (allowed: {', '.join(keys)})")
    return data


def scenario_files(directory=SCENARIO_DIR):
    """All scenario files, sorted by name."""
    return sorted(Path(directory).glob("*.toml"))


def _line_of(text, *tokens, table=""):
    """Line number of the first line that contains all ``tokens`` outside comments, preferring
    one where the first token is assigned (``token =``) and, for a key under ``components.NAME``,
    the lines of that component's table (0 if none)."""
    lines = [line.split("#")[0] if '"' not in line.split("#")[0] else line for line in text.splitlines()]
    start = next((i for i, line in enumerate(lines) if line.strip() == f"[{table}]"), 0) if table else 0
    order = list(range(start, len(lines))) + list(range(0, start))
    assigned = re.compile(rf"(^|[\s{{,]){re.escape(tokens[0])}\s*=") if tokens else None
    for strict in (True, False):
        for i in order:
            if all(t in lines[i] for t in tokens) and (not strict or (assigned and assigned.search(lines[i]))):
                return i + 1
    return 0


class _Ctx:
    def __init__(self, path, text):
        self.path, self.text = path, text
        self.cli = {}  # key -> the command-line option that gave its value

    def error(self, key, message, *tokens):
        if key in self.cli:
            return ScenarioError(f"{self.path}: [{self.cli[key]}] {message}")
        parts = key.split(".")
        table = ".".join(parts[:2]) if parts[0] == "components" and len(parts) > 2 else ""
        tokens = tokens or (parts[-1],)
        line = 0
        if len(parts) > 3 and parts[2] in ("parameters", "inputs"):  # a key in the component's inline table first
            line = _line_of(self.text, *tokens, parts[2], table=table)
        line = line or _line_of(self.text, *tokens, table=table)
        where = f"{self.path}:{line}" if line else str(self.path)
        return ScenarioError(f"{where}: [{key}] {message}")


def _expand(variables, name):
    """``name`` itself, or its elements ``name[...]`` in declaration order."""
    if name in variables:
        return [name]
    return [v for v in variables if v.startswith(name + "[")]


def _recorded(ctx, key, ref, components, record):
    """:func:`_split`, and every element of ``ref`` must be recorded (metrics and figures are
    computed from the record)."""
    comp, names = _split(ctx, key, ref, components)
    missing = [n for n in names if (comp, n) not in record]
    if missing:
        raise ctx.error(key, f"'{comp}.{missing[0]}' is not recorded: add '{ref}' to record", ref)
    return comp, names


def _split(ctx, key, ref, components):
    comp, _, var = ref.partition(".")
    if not var:
        raise ctx.error(key, f"'{ref}' must be written component.variable", ref)
    if comp not in components:
        raise ctx.error(key, f"unknown component '{comp}' in '{ref}' (components: {', '.join(components)})", ref)
    names = _expand(components[comp].variables, var)
    if not names:
        raise ctx.error(key, f"component '{comp}' ({components[comp].fmu.name}) has no variable '{var}'", ref)
    return comp, names


def _bus(ctx, key, pair, components):
    """``["A", "B"]`` or ``["A", "B.prefix"]``: every input ``prefix + X`` of B fed by output X of A."""
    src, (dst, _, prefix) = pair[0], pair[1].partition(".")
    for c in (src, dst):
        if c not in components:
            raise ctx.error(key, f"unknown component '{c}' in {pair!r} (components: {', '.join(components)})", c)
    prefix = prefix + "." if prefix else ""
    outputs = {n for n, v in components[src].variables.items() if v.causality == "output"}
    dnames = [
        n
        for n, v in components[dst].variables.items()
        if v.causality == "input" and n.startswith(prefix) and n[len(prefix) :] in outputs
    ]
    if not dnames:
        raise ctx.error(key, f"no input of '{pair[1]}' matches an output of '{src}' by name", src)
    return src, [n[len(prefix) :] for n in dnames], dst, dnames


def load_scenario(path, fmu_dir, overrides=None, stop_time=None):
    """Read and validate a scenario file against the FMUs in ``fmu_dir``.

    Parameters
    ----------
    path : path of the scenario's TOML file.
    fmu_dir : folder of the FMUs that components name by model (``fmu = "BallbotPlant"``).
    overrides : ``{"comp.variable": value}``, parameter or input values that replace the file's
        (``ballbot run --set``); validated like the file's, errors name the option.
    stop_time : stop time (s) that replaces the file's (``ballbot run --stop``).

    Raises
    ------
    ScenarioError
        For anything that would make the run fail or mean something else than written.
    """
    path = Path(path)
    ctx = _Ctx(path, read_text(path))
    data = _toml(ctx)
    given = _command_line_values(ctx, data, overrides or {}, stop_time)
    step, start, stop, n_steps = _timing(ctx, data)
    algorithm = data.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise ctx.error("algorithm", f"unknown algorithm '{algorithm}' (use {' or '.join(ALGORITHMS)})", "algorithm")
    raw_components = data.get("components")
    if not isinstance(raw_components, dict) or not raw_components:
        raise ctx.error("components", "a scenario needs at least one [components.NAME] table", "components")
    components = {
        name: _component(ctx, name, spec, Path(fmu_dir), step, given.get(name, {}))
        for name, spec in raw_components.items()
    }
    connections = _connections(ctx, data, components)
    _check_periods(ctx, components, n_steps, step)
    record = _record(ctx, data, components)
    record_steps = _record_steps(ctx, data, step, n_steps, len(record))
    stop_when = _stop_when(ctx, data, components)
    metrics, expect, figures = _evaluation(ctx, data, components, record)
    return Scenario(
        name=path.stem,
        path=path,
        description=data.get("description", ""),
        overrides={**({"stop": float(stop_time)} if stop_time is not None else {}), **(overrides or {})},
        thesis=data.get("thesis", ""),
        step=float(step),
        start=float(start),
        stop=float(stop),
        algorithm=algorithm,
        components=components,
        connections=connections,
        record=record,
        record_steps=record_steps,
        stop_when=stop_when,
        metrics=metrics,
        expect=expect,
        figures=figures,
    )


def _toml(ctx):
    """The scenario file's tables, with only the known top-level keys."""
    try:
        data = tomllib.loads(ctx.text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{ctx.path}: not valid TOML: {e}") from None
    for key in data:
        if key not in TOP_KEYS:
            raise ctx.error(key, f"unknown key '{key}' (allowed: {', '.join(sorted(TOP_KEYS))})", key)
    return data


def _timing(ctx, data):
    """``(step, start, stop, number of steps)``: positive step, finite times, stop on the grid."""
    step = data.get("step")
    if not _number(step) or step <= 0:
        raise ctx.error("step", f"the communication step must be a positive number, got {step!r}", "step")
    start = data.get("start", 0.0)
    if not _number(start):
        raise ctx.error("start", f"the start time must be a finite number, got {start!r}", "start")
    stop = data.get("stop")
    if not _number(stop) or not stop > start:
        raise ctx.error(
            "stop", f"the stop time must be a finite number greater than start = {start}, got {stop!r}", "stop"
        )
    n = (stop - start) / step
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ctx.error("stop", f"stop - start = {stop - start} is not a multiple of step = {step}", "stop")
    return step, start, stop, int(round(n))


def _connections(ctx, data, components):
    """The expanded ``(src comp, src var, dst comp, dst var)`` list; every input driven once."""
    connections, driven = [], {}
    if not isinstance(data.get("connections", []), list):
        raise ctx.error(
            "connections",
            f'connections is a list of ["source", "destination"] pairs, got {data["connections"]!r}',
            "connections",
        )
    for i, pair in enumerate(data.get("connections", [])):
        for link in _pairs(ctx, f"connections[{i}]", pair, components):
            _check_link(ctx, f"connections[{i}]", pair, link, components, driven)
            connections.append(link)
    for cname, comp in components.items():
        for vname, v in comp.variables.items():
            if v.causality == "input" and (cname, vname) not in driven and vname not in comp.inputs:
                raise ctx.error(
                    f"components.{cname}",
                    f"input '{cname}.{vname}' is not connected and has no "
                    f"constant value (add a connection or components.{cname}.inputs)",
                    f"[components.{cname}]",
                )
    return connections


def _pairs(ctx, key, pair, components):
    """The element-wise ``(sc, s, dc, d)`` links of one connection entry."""
    if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(p, str) for p in pair)):
        raise ctx.error(
            key,
            f'a connection is a pair ["comp.output", "comp.input"], got {pair!r}',
            str(pair[0]) if pair else "connections",
        )
    if "." in pair[0]:
        (sc, snames), (dc, dnames) = (_split(ctx, key, ref, components) for ref in pair)
    else:
        sc, snames, dc, dnames = _bus(ctx, key, pair, components)
    if len(snames) != len(dnames):
        raise ctx.error(key, f"'{pair[0]}' has {len(snames)} elements but '{pair[1]}' has {len(dnames)}", pair[0])
    return [(sc, s, dc, d) for s, d in zip(snames, dnames, strict=True)]


def _check_link(ctx, key, pair, link, components, driven):
    """Output to input, same type, an input driven once and not also given a constant."""
    sc, s, dc, d = link
    sv, dv = components[sc].variables[s], components[dc].variables[d]
    if sv.causality != "output":
        raise ctx.error(key, f"'{sc}.{s}' is not an output (causality {sv.causality})", pair[0])
    if dv.causality != "input":
        raise ctx.error(key, f"'{dc}.{d}' is not an input (causality {dv.causality})", pair[1])
    if sv.type != dv.type:
        raise ctx.error(key, f"type mismatch: '{sc}.{s}' is {sv.type} but '{dc}.{d}' is {dv.type}", pair[0])
    if (dc, d) in driven:
        raise ctx.error(key, f"input '{dc}.{d}' is connected twice (also from '{driven[(dc, d)]}')", pair[1])
    if d in components[dc].inputs:
        raise ctx.error(key, f"input '{dc}.{d}' is both connected and given a constant value", pair[1])
    driven[(dc, d)] = f"{sc}.{s}"


def _check_periods(ctx, components, n_steps, step):
    for cname, comp in components.items():
        if n_steps % comp.period_steps:
            raise ctx.error(
                f"components.{cname}.period",
                f"stop - start = {n_steps * step:g} is not a multiple of the "
                f"period {comp.period_steps * step} of '{cname}'",
                "period",
            )


def _record(ctx, data, components):
    """The recorded ``(comp, var)`` list (default: every Real and Boolean output)."""
    if "record" in data and not (isinstance(data["record"], list) and all(isinstance(r, str) for r in data["record"])):
        raise ctx.error("record", f'record is a list of "component.variable" names, got {data["record"]!r}', "record")
    every = [
        f"{c}.{v}"
        for c, comp in components.items()
        for v, mv in comp.variables.items()
        if mv.causality == "output" and mv.type in ("Real", "Boolean")
    ]
    record = []
    for ref in data.get("record", every):
        comp, names = _split(ctx, "record", ref, components)
        for n in names:
            v = components[comp].variables[n]
            if v.causality != "output" or v.type not in ("Real", "Boolean"):
                raise ctx.error(
                    "record",
                    f"'{comp}.{n}' is a {v.type} {v.causality}: only Real and Boolean outputs are recorded",
                    ref,
                )
            record.append((comp, n))
    return record


def _record_steps(ctx, data, step, n_steps, n_signals):
    """Master steps per recorded row; the record must fit in MAX_RECORD_BYTES."""
    record_step = data.get("record_step", step)
    rs = record_step / step if _number(record_step) else float("nan")
    if not rs >= 1 or abs(rs - round(rs)) > 1e-9:
        raise ctx.error("record_step", f"record_step must be a positive multiple of step = {step}", "record_step")
    rows = n_steps // int(round(rs)) + 2
    if rows * max(1, n_signals) * 8 > MAX_RECORD_BYTES:
        raise ctx.error(
            "stop",
            f"recording {n_signals} signals for {rows} samples needs "
            f"{rows * n_signals * 8 / 2**30:.3g} GiB (the limit is {MAX_RECORD_BYTES / 2**30:g} GiB): "
            "shorten the run, record fewer signals or set record_step",
            "stop",
        )
    return int(round(rs))


def _stop_when(ctx, data, components):
    if "stop_when" not in data:
        return None
    comp, names = _split(ctx, "stop_when", data["stop_when"], components)
    if len(names) != 1 or components[comp].variables[names[0]].type != "Boolean":
        raise ctx.error("stop_when", f"stop_when must name one Boolean output, got '{data['stop_when']}'", "stop_when")
    return comp, names[0]


def _evaluation(ctx, data, components, record):
    """``(metrics, expect, figures)``, every signal they name recorded."""
    from scenarios.format.metrics import validate_metrics

    metrics = data.get("metrics", {})
    expect = data.get("expect", {})
    try:
        validate_metrics(metrics, expect, lambda ref: _recorded(ctx, "metrics", ref, components, record))
    except ValueError as e:
        if isinstance(e, ScenarioError):
            raise
        key = str(e).split("'")[1] if "'" in str(e) else "metrics"
        raise ctx.error(f"metrics.{key}", str(e), key) from None
    figures = data.get("figures", [])
    for i, fig in enumerate(figures):
        spectrum = [fig[k] for k in ("spectrogram", "angles") if k in fig]
        if "spectrogram" in fig:
            bad = next(
                (
                    k
                    for k in ("switches", "window", "f_max")
                    if (k in fig or k == "switches") and not _positive(fig.get(k))
                ),
                None,
            )
            if "angles" not in fig or bad:
                raise ctx.error(
                    f"figures[{i}]",
                    "a spectrogram needs angles (the wheel angles) and switches, and takes window (s) and f_max (Hz): "
                    f"positive numbers{f' (got {bad} = {fig.get(bad)!r})' if bad else ''}",
                    "spectrogram",
                )
        for ref in (
            fig.get("signals", [])
            + fig.get("xy", [])
            + fig.get("difference", [])
            + fig.get("rotation_error", [])
            + spectrum
        ):
            _recorded(ctx, f"figures[{i}]", ref, components, record)
    return metrics, expect, figures


def _command_line_values(ctx, data, overrides, stop):
    """Put ``--stop`` into ``data`` and sort ``--set comp.variable=value`` by component; the
    errors of these values name the option, not a line of the file."""
    if stop is not None:
        data["stop"] = stop
        ctx.cli["stop"] = f"--stop {stop!r}"
    by_component = {}
    names = list(data.get("components") or {})
    for ref, value in overrides.items():
        comp, _, var = ref.partition(".")
        if not var or comp not in names:
            raise ScenarioError(
                f"{ctx.path}: [--set {ref}] "
                + (
                    f"unknown component '{comp}'{_did_you_mean(comp, names)} (components: {', '.join(names)})"
                    if var
                    else "write --set component.variable=value"
                )
            )
        by_component.setdefault(comp, {})[var] = value
    return by_component


def _did_you_mean(name, candidates):
    close = difflib.get_close_matches(name, list(candidates), n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


def _component(ctx, name, spec, fmu_dir, step, given=None):
    """One ``[components.NAME]`` table, checked against its FMU's model description."""
    key = f"components.{name}"
    if not isinstance(spec, dict):
        raise ctx.error(key, "a component is a table with at least 'fmu'", f"[components.{name}]")
    for k in spec:
        if k not in COMPONENT_KEYS:
            raise ctx.error(f"{key}.{k}", f"unknown key '{k}' (allowed: {', '.join(sorted(COMPONENT_KEYS))})", k)
    fmu, md = _fmu_of(ctx, key, spec.get("fmu"), fmu_dir)
    comp = Component(name=name, fmu=fmu, variables={v.name: v for v in md.modelVariables})
    sets = spec.get("parameter_set", [])
    if sets == [] and "parameter_set" in spec:
        raise ctx.error(f"{key}.parameter_set", "an empty list of parameter sets", "parameter_set")
    for set_name in sets if isinstance(sets, list) else [sets]:  # in order: a later set overrides
        comp.parameters.update(_parameter_set(ctx, key, set_name, comp))
    for table in ("parameters", "inputs"):
        if not isinstance(spec.get(table, {}), dict):
            raise ctx.error(f"{key}.{table}", f"{table} is a table {{ name = value, ... }}, got {spec[table]!r}", table)
    spec = _with_command_line_values(ctx, key, spec, comp.variables, given or {})
    for pname, value in spec.get("parameters", {}).items():
        comp.parameters.update(_values(ctx, f"{key}.parameters.{pname}", pname, value, comp, "parameter"))
    _count_rows(ctx, key, spec, comp.variables, comp)
    for iname, value in spec.get("inputs", {}).items():
        comp.inputs.update(_values(ctx, f"{key}.inputs.{iname}", iname, value, comp, "input"))
    if "period" in spec:
        comp.period_steps = _period_steps(ctx, f"{key}.period", spec["period"], step)
    classes = parameter_classes(comp.fmu)  # none for an FMU from elsewhere
    _design_period(ctx, key, comp, step, classes)
    _validate_library_parameters(ctx, key, spec, comp, classes)
    return comp


def _parameter_set(ctx, key, set_name, comp):
    """The fields of a named parameter set that the component's FMU has (a controller has no
    tau_max), or the values of a parameter-set file ``NAME.toml`` (``ballbot tune`` writes one)."""
    if isinstance(set_name, str) and set_name.endswith(".toml"):
        return _parameter_file(ctx, key, set_name, comp)
    if set_name not in PARAMETER_SETS:
        raise ctx.error(
            f"{key}.parameter_set",
            f"unknown parameter set '{set_name}' (known: {', '.join(PARAMETER_SETS)})",
            "parameter_set",
        )
    variables = comp.variables
    chosen = {
        n: v
        for n, v in _flatten(dataclasses.asdict(PARAMETER_SETS[set_name])).items()
        if n in variables and variables[n].causality == "parameter"
    }
    if not chosen:
        raise ctx.error(
            f"{key}.parameter_set",
            f"FMU '{comp.fmu.stem}' has none of the parameters of set '{set_name}'",
            "parameter_set",
        )
    return chosen


def _parameter_file(ctx, key, name, comp):
    """The values of a parameter-set file: a TOML table ``{parameter = value}`` of the component's
    parameters, relative to the scenario file; each value checked like the scenario's own."""
    path = Path(name) if Path(name).is_absolute() else ctx.path.parent / name
    comp.parameter_files.append(path)
    where = f"{key}.parameter_set"
    try:
        values = tomllib.loads(read_text(path))
    except ScenarioError as e:
        raise ctx.error(where, f"cannot read the parameter set: {e}", "parameter_set") from None
    except tomllib.TOMLDecodeError as e:
        raise ctx.error(where, f"parameter set {path} is not valid TOML: {e}", "parameter_set") from None
    chosen = {}
    for token, value in values.items():
        try:
            chosen.update(_values(ctx, where, token, value, comp, "parameter"))
        except ScenarioError as e:  # the same message, at the scenario's parameter_set line
            message = str(e).split(f"[{where}] ", 1)[-1]
            raise ctx.error(where, f"{message} (in the parameter set {path})", "parameter_set") from None
    return chosen


def _values(ctx, key, token, value, comp, causality):
    """``{variable: value}`` of one parameter or input entry (vectors expanded), each checked
    for existence, causality, shape and type."""
    variables, fmu_name = comp.variables, comp.fmu.stem
    _check_shape(ctx, key, token, variables, value, fmu_name)
    flat = _flatten({token: value})
    for n, v in flat.items():
        if n not in variables or (causality == "input" and variables[n].causality != "input"):
            candidates = [v.name for v in variables.values() if v.causality == causality]
            raise ctx.error(key, f"FMU '{fmu_name}' has no {causality} '{n}'{_did_you_mean(n, candidates)}", token)
        if variables[n].causality != causality:
            raise ctx.error(
                key, f"'{n}' of FMU '{fmu_name}' is not a {causality} (causality {variables[n].causality})", token
            )
        _check_value(ctx, key, token, variables[n], v)
    return flat


def _period_steps(ctx, key, period, step):
    """Master steps per own step of a multirate component: a positive multiple of the step."""
    m = period / step if _number(period) else float("nan")
    if not (m >= 1 and abs(m - round(m)) < 1e-9):
        raise ctx.error(key, f"period {period!r} must be a positive multiple of step = {step}", "period")
    return int(round(m))


def _fmu_of(ctx, key, ref, fmu_dir):
    """The FMU file a component names and its model description.

    ``fmu = "BallbotPlant"`` is a model of ``fmu_dir``; ``fmu = "path/to/X.fmu"`` any FMI 2.0
    co-simulation FMU (from any tool), relative to the scenario file. It must be readable, be
    FMI 2.0 co-simulation and carry a binary for this platform.
    """
    from fmpy import platform, supported_platforms

    if not isinstance(ref, str) or not ref:
        raise ctx.error(f"{key}.fmu", f"fmu names a model of {fmu_dir} or an .fmu file, got {ref!r}", "fmu")
    if ref.endswith(".fmu"):
        fmu = (ctx.path.parent / ref).resolve()
        if not fmu.is_file():
            raise ctx.error(f"{key}.fmu", f"no FMU file {fmu}", "fmu")
    elif "/" in ref or "\\" in ref:
        raise ctx.error(
            f"{key}.fmu", f"'{ref}' is neither a model name of {fmu_dir} (no folders) nor a path to an .fmu file", "fmu"
        )
    else:
        fmu = fmu_dir / f"{ref}.fmu"
        if not fmu.is_file():
            known = [p.stem for p in fmu_dir.glob("*.fmu")]
            listing = ", ".join(sorted(known)) or "none: run 'ballbot build'"
            raise ctx.error(
                f"{key}.fmu", f"unknown FMU '{ref}'{_did_you_mean(ref, known)} (in {fmu_dir}: {listing})", "fmu"
            )
    try:
        md = description(fmu)
        platforms = supported_platforms(str(fmu))
    except Exception as e:  # a truncated or foreign file: zipfile, XML, fmpy errors
        raise ctx.error(f"{key}.fmu", f"{fmu} is not a readable FMU ({type(e).__name__}: {e})", "fmu") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise ctx.error(
            f"{key}.fmu",
            f"{fmu.name} is FMI {md.fmiVersion} "
            f"{'co-simulation' if md.coSimulation else 'model exchange only'}: the master runs FMI 2.0 "
            "co-simulation FMUs",
            "fmu",
        )
    if platform not in platforms:
        raise ctx.error(
            f"{key}.fmu", f"{fmu.name} has no binary for {platform} (it has: {', '.join(platforms) or 'none'})", "fmu"
        )
    return fmu, md


def _count_rows(ctx, key, spec, variables, comp):
    """A matrix parameter ``X`` given by its leading rows, beside an Integer parameter ``n_X``
    (the ReferenceGenerator's ``vertices`` and ``n_vertices``): ``n_X`` is the number of rows
    given, and a different ``n_X`` in the file is an error (no silent default rows, no ignored
    ones)."""
    for pname, value in spec.get("parameters", {}).items():
        count = f"n_{pname}"
        var = variables.get(count)
        if not (
            var is not None
            and var.type == "Integer"
            and isinstance(value, list)
            and value
            and all(isinstance(r, list) for r in value)
        ):
            continue
        given = spec["parameters"].get(count)
        if given is not None and given != len(value):
            raise ctx.error(
                f"{key}.parameters.{count}",
                f"'{count}' = {given!r} but {len(value)} rows of '{pname}' are given",
                count,
            )
        comp.parameters[count] = len(value)


def _with_command_line_values(ctx, key, spec, variables, given):
    """``spec`` with the ``--set`` values of this component added to its parameters or inputs
    (by the variable's causality; an unknown name is checked as a parameter)."""
    if not given:
        return spec
    spec = {**spec, "parameters": dict(spec.get("parameters", {})), "inputs": dict(spec.get("inputs", {}))}
    for var, value in given.items():
        base = var.split("[")[0]
        kind = (
            "inputs"
            if any(
                n == var or n.startswith(base + "[")
                for n, v in variables.items()
                if v.causality == "input" and n.split("[")[0] == base
            )
            else "parameters"
        )
        spec[kind][var] = value
        ctx.cli[f"{key}.{kind}.{var}"] = f"--set {key.split('.', 1)[1]}.{var}"
    return spec


def _check_shape(ctx, key, token, variables, value, fmu_name):
    """A list value must give every element of the FMU's vector, and every column of the rows it
    gives of a matrix (a matrix may give its leading rows only: the ReferenceGenerator's vertices);
    a scalar variable takes no list."""
    if not isinstance(value, (list, tuple)):
        return
    elements = [n for n in variables if n.startswith(f"{token}[")]
    if not elements:
        if token in variables:
            raise ctx.error(key, f"'{token}' of FMU '{fmu_name}' is a scalar, got a list of {len(value)}", token)
        return  # an unknown name: reported by the caller with its elements
    matrix = "," in elements[0]
    if not matrix and any(isinstance(x, (list, tuple)) for x in value):
        raise ctx.error(
            key, f"'{token}' of FMU '{fmu_name}' is a vector of {len(elements)} numbers; the value is nested", token
        )
    given = set(_flatten({token: value}))
    rows = {n.split(",")[0] for n in given}
    wanted = {n for n in elements if n.split(",")[0] in rows} if matrix else set(elements)
    if given != wanted:
        what = "rows of" if matrix else "elements,"
        n_rows = len({n.split(",")[0] for n in elements})
        size = f"{n_rows} {what} {len(elements) // n_rows} columns" if matrix else f"{len(elements)} elements"
        raise ctx.error(key, f"'{token}' of FMU '{fmu_name}' has {size}; the value gives {len(given)} numbers", token)


def _validate_library_parameters(ctx, key, spec, comp, classes):
    """Check the component's parameter values with the library classes the FMU declares (its
    vendor annotation), the way the FMU checks them at initialisation
    (plant.params.parameters_from_values): every value the FMU would reject is an error here,
    with the file, line and key of the value at fault."""
    import importlib

    from plant.params import parameters_from_values

    values = {
        n: _typed(comp.parameters.get(n, v.start), v.type)
        for n, v in comp.variables.items()
        if v.causality == "parameter"
    }
    for name in classes:
        module, _, cls_name = name.partition(":")
        if module.split(".")[0] not in ("plant", "controller", "observer"):
            continue
        try:
            parameters_from_values(getattr(importlib.import_module(module), cls_name), values)
        except (ValueError, TypeError) as e:
            bad = next(
                (
                    p
                    for p in sorted(spec.get("parameters", {}), key=len, reverse=True)
                    if f"'{p}'" in str(e) or f"'{p}[" in str(e)
                ),
                None,
            )
            where = f"{key}.parameters.{bad}" if bad else (f"{key}.parameter_set" if "parameter_set" in spec else key)
            raise ctx.error(where, f"{e} (FMU '{comp.fmu.stem}')", bad or "parameter_set") from None


def _design_period(ctx, key, comp, step, classes):
    """A project FMU's ``period`` parameter is the sampling period its discrete design is made
    for (the LQR's and the Kalman filter's ZOH models): it takes the component's period; a
    different value in the file is an error, not a run that fails at its first step. Given on the
    command line (``--set ctrl.period=0.001``), it sets the component's period as well."""
    var = comp.variables.get("period")
    if var is None or var.causality != "parameter" or not classes:
        return
    given = comp.parameters.get("period")
    if given is not None and f"{key}.parameters.period" in ctx.cli:  # --set comp.period=T: sampled and designed at T
        comp.period_steps = _period_steps(ctx, f"{key}.parameters.period", given, step)
    period = comp.period_steps * step
    if given is not None and not abs(float(given) - period) <= 1e-9 * period:
        raise ctx.error(
            f"{key}.parameters.period",
            f"parameter 'period' of FMU '{comp.fmu.stem}' is the period its "
            f"design is made for and must be the component's period, {period:g} s; got {given!r}",
            "period",
        )
    comp.parameters.setdefault("period", period)


def _typed(value, typ):
    """A model-description start value (a string) or a scenario value as the Python type."""
    if typ == "Real":
        return float(value)
    if typ == "Integer":
        return int(value)
    if typ == "Boolean":
        return value if isinstance(value, bool) else str(value).lower() == "true"
    return str(value)


def _positive(x):
    return _number(x) and x > 0


def _number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


_PY_TYPES = {"Real": (int, float), "Integer": (int,), "Boolean": (bool,), "String": (str,)}


def _check_value(ctx, key, token, var, value):
    """A value given in a scenario must have the FMU variable's type."""
    ok = isinstance(value, _PY_TYPES.get(var.type, ())) and not (
        var.type in ("Real", "Integer") and isinstance(value, bool)
    )
    if ok and var.type == "Real" and not math.isfinite(value):
        ok = False
    if ok and var.type == "Integer" and not -(2**31) <= value < 2**31:
        raise ctx.error(key, f"'{var.name}' is a 32-bit Integer; {value!r} is out of its range", token)
    if ok and var.type in ("Real", "Integer"):
        for bound, beyond in (
            ("min", value < float(var.min) if var.min is not None else False),
            ("max", value > float(var.max) if var.max is not None else False),
        ):
            if beyond:
                raise ctx.error(
                    key,
                    f"'{var.name}' = {value!r} is beyond its {bound} {getattr(var, bound)} (model description)",
                    token,
                )
    if not ok:
        raise ctx.error(key, f"'{var.name}' is {var.type}; the value {value!r} is not", token)


def _flatten(d):
    """``{"theta0": [a, b, c]}`` -> ``{"theta0[1]": a, ...}``; nested lists give ``[i,j]``."""
    out = {}
    for k, v in d.items():
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v, 1):
                if isinstance(x, (list, tuple)):
                    for j, y in enumerate(x, 1):
                        out[f"{k}[{i},{j}]"] = y
                else:
                    out[f"{k}[{i}]"] = x
        else:
            out[k] = v
    return out
