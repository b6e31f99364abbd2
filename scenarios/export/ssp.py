"""Export a scenario as an SSP 1.0 package (System Structure and Parameterization).

``ballbot export-ssp NAME`` writes ``NAME.ssp``: ``SystemStructure.ssd`` (the components with
their connectors and their own parameter bindings, the connections, the default experiment), the
FMUs under ``resources/`` and, for each component with values to set, ``resources/COMPONENT.ssv``
with its parameter values and constant inputs (start values of inputs no connection drives),
named as the FMU's variables. A component's binding is the place both libcosim and fmpy's SSP
reader look for it; libcosim ignores bindings at system level. The files validate against the
SSP 1.0 schemas (fmpy ships them; ``read_ssd`` checks).

SSP 1.0 has no communication step, stepping order, component periods, stop conditions, records,
metrics or expectations. The step and the periods are written as annotations libcosim reads
(``com.opensimulationplatform``: ``osp:FixedStepAlgorithm``, ``osp:StepSizeHint``), everything
else as this project's annotation only; :func:`limitations` lists what a scenario loses, and
:func:`export_ssp` passes each item to ``warn`` and into the package (a comment and an annotation).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree.ElementTree import Comment, Element, SubElement, register_namespace, tostring

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"}
#: annotation types: the Open Simulation Platform's (read by libcosim) and this project's
OSP, BALLBOT = "com.opensimulationplatform", "org.ballbot-fmi.master"

__all__ = ["export_ssp", "limitations", "component_values", "SspExportError"]


class SspExportError(ValueError):
    """A part of a scenario that an SSP 1.0 package cannot hold at all, named in the message."""


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def _value(v, typ):
    if typ == "Boolean":
        return "true" if v else "false"
    if typ == "Real":
        return repr(float(v))
    return str(v)


def component_values(comp):
    """``[(variable, type, value)]``: the parameter values and constant inputs of one component.

    Parameters
    ----------
    comp : scenarios.format.scenario.Component
        A component of a validated scenario.

    Returns
    -------
    list of tuple
        The FMU variable's name, its FMI type and the scenario's value, parameters first.
    """
    return [(var, comp.variables[var].type, value) for var, value in {**comp.parameters, **comp.inputs}.items()]


def _check_types(scenario):
    """Refuse a value or connection of a type this export cannot write (SSP connectors and
    parameter values are written for Real, Integer, Boolean and String only).

    Raises
    ------
    SspExportError
        Naming the component and variable.
    """
    used = [
        (name, var, "a value") for name, comp in scenario.components.items() for var, _, _ in component_values(comp)
    ]
    used += [(c, v, "a connection") for s, sv, d, dv in scenario.connections for c, v in ((s, sv), (d, dv))]
    for name, var, what in used:
        typ = scenario.components[name].variables[var].type
        if typ not in TYPES:
            raise SspExportError(
                f"{name}.{var} is an {typ} variable with {what}: the SSP export writes only "
                f"{', '.join(TYPES)} connectors and values"
            )


def limitations(scenario):
    """What an SSP 1.0 package of ``scenario`` does not carry, or carries only as an annotation.

    Parameters
    ----------
    scenario : scenarios.format.scenario.Scenario
        A validated scenario.

    Returns
    -------
    list of str
        One message per part of the scenario, each naming the scenario key. Carried and not listed:
        start and stop (``DefaultExperiment``), parameter values and parameter sets (as values),
        constant inputs (start values in the component's binding), connections, the description.
    """
    sc, out = scenario, []
    out.append(
        f"step = {sc.step!r} s is not in SSP 1.0 (its DefaultExperiment has no step): written as libcosim's "
        "osp:FixedStepAlgorithm annotation, other importers must be given it"
    )
    if sc.algorithm == "gauss-seidel" and len(sc.components) > 1:
        out.append(
            f'algorithm = "gauss-seidel" (order {", ".join(sc.components)}) is not in SSP 1.0: fixed-step '
            "importers (libcosim, fmpy) step every component on the others' outputs of the previous step "
            "(Jacobi), a step of delay on each connection; the order is in this project's annotation only"
        )
    for name, comp in sc.components.items():
        if comp.period_steps > 1:
            out.append(
                f"components.{name}.period = {comp.period_steps * sc.step!r} s is not in SSP 1.0: written as "
                "an osp:StepSizeHint annotation, which libcosim applies (it passes a slower component's outputs "
                "to a faster one only at common multiples of their periods, up to a period later than this "
                "project's master); other importers step it at every step"
            )
    if sc.stop_when:
        out.append(f'stop_when = "{".".join(sc.stop_when)}" is not carried: an importer runs to the stop time')
    out.append(
        f"record ({len(sc.record)} signals every {sc.record_steps * sc.step!r} s) is not carried: an importer "
        "records what it is asked for"
    )
    for key in ("metrics", "expect", "figures"):
        if getattr(sc, key):
            out.append(
                f"{key} ({len(getattr(sc, key))}) are not carried: nothing in the package computes or checks them"
            )
    return out


def _annotation(parent, kind):
    """A new ``ssc:Annotation`` of type ``kind`` under ``parent``'s ``ssd:Annotations``."""
    annotations = parent.find(_q("ssd", "Annotations"))
    if annotations is None:
        annotations = SubElement(parent, _q("ssd", "Annotations"))
    return SubElement(annotations, _q("ssc", "Annotation"), {"type": kind})


def _ssv(name, values):
    root = Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = SubElement(root, _q("ssv", "Parameters"))
    for var, typ, value in values:
        p = SubElement(params, _q("ssv", "Parameter"), {"name": var})
        SubElement(p, _q("ssv", TYPES[typ]), {"value": _value(value, typ)})
    return root


def _component(elements, scenario, name, comp, connected):
    """One ``ssd:Component``: connectors, its own parameter binding, its period as a step-size hint."""
    c = SubElement(
        elements,
        _q("ssd", "Component"),
        {"name": name, "source": f"resources/{comp.fmu.name}", "type": "application/x-fmu-sharedlibrary"},
    )
    connectors = SubElement(c, _q("ssd", "Connectors"))
    for var, v in comp.variables.items():
        # every output, and the inputs that a connection drives (a constant input is a start value
        # in the binding: an unconnected input connector would be wired to a stale source by
        # fmpy's SSP master, whose connection lookup assumes every input is used)
        if v.type in TYPES and (v.causality == "output" or (v.causality == "input" and (name, var) in connected)):
            conn = SubElement(connectors, _q("ssd", "Connector"), {"name": var, "kind": v.causality})
            SubElement(conn, _q("ssc", TYPES[v.type]))
    if component_values(comp):
        SubElement(
            SubElement(c, _q("ssd", "ParameterBindings")),
            _q("ssd", "ParameterBinding"),
            {"source": f"resources/{name}.ssv"},
        )
    if comp.period_steps > 1:
        SubElement(_annotation(c, OSP), _q("osp", "StepSizeHint"), {"value": repr(comp.period_steps * scenario.step)})


def _master_annotation(system, scenario, notes):
    """This project's annotation: the master semantics and what the package does not carry."""
    sc = scenario
    master = SubElement(
        _annotation(system, BALLBOT),
        "Master",
        {
            "algorithm": sc.algorithm,
            "step": repr(sc.step),
            "order": " ".join(sc.components),
            "periods": " ".join(f"{n}={c.period_steps * sc.step!r}" for n, c in sc.components.items()),
            "thesis": sc.thesis,
        },
    )
    for note in notes:
        SubElement(master, "NotCarried").text = note


def _ssd(scenario, notes):
    sc = scenario
    root = Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": sc.name})
    root.append(
        Comment(
            " What this package does not carry, or carries as an annotation only (ballbot "
            "export-ssp):\n     - " + "\n     - ".join(n.replace("--", "-") for n in notes) + " "
        )
    )
    system = SubElement(root, _q("ssd", "System"), {"name": sc.name, "description": sc.description})
    elements = SubElement(system, _q("ssd", "Elements"))
    connected = {(dst, dv) for _, _, dst, dv in sc.connections}
    for name, comp in sc.components.items():
        _component(elements, sc, name, comp, connected)
    connections = SubElement(system, _q("ssd", "Connections"))
    for src, sv, dst, dv in sc.connections:
        SubElement(
            connections,
            _q("ssd", "Connection"),
            {"startElement": src, "startConnector": sv, "endElement": dst, "endConnector": dv},
        )
    _master_annotation(system, sc, notes)
    experiment = SubElement(
        root, _q("ssd", "DefaultExperiment"), {"startTime": repr(sc.start), "stopTime": repr(sc.stop)}
    )
    algorithm = SubElement(_annotation(experiment, OSP), _q("osp", "Algorithm"))
    SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(sc.step)})
    return root


def _xml(element):
    return tostring(element, encoding="UTF-8", xml_declaration=True)


def export_ssp(scenario, out_path, warn=None):
    """Write the SSP package of ``scenario`` to ``out_path``.

    Parameters
    ----------
    scenario : scenarios.format.scenario.Scenario
        A validated scenario.
    out_path : str or pathlib.Path
        The ``.ssp`` file to write (its folder is created).
    warn : callable, optional
        Called with each message of :func:`limitations` (the messages are in the package too).

    Returns
    -------
    pathlib.Path
        ``out_path``.

    Raises
    ------
    SspExportError
        For a value or connection the package cannot hold (nothing is written then).
    """
    _check_types(scenario)
    notes = limitations(scenario)
    for note in notes if warn is not None else ():
        warn(note)
    for prefix, uri in NS.items():
        register_namespace(prefix, uri)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out_path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", _xml(_ssd(scenario, notes)))
        for name, comp in scenario.components.items():
            if component_values(comp):
                z.writestr(f"resources/{name}.ssv", _xml(_ssv(name, component_values(comp))))
        for fmu in sorted({c.fmu for c in scenario.components.values()}):
            z.write(fmu, f"resources/{fmu.name}")
    return out_path
