"""Export a scenario as an SSP 1.0 package (System Structure and Parameterization).

``ballbot export-ssp NAME`` writes ``NAME.ssp``: ``SystemStructure.ssd`` (the components with
their connectors, the connections, a parameter binding and the default experiment), the FMUs
under ``resources/`` and ``resources/NAME.ssv`` with every parameter value and constant input of
the scenario, named ``component.variable``. The files validate against the SSP 1.0 schemas
(fmpy ships them; ``read_ssd`` checks). The master semantics of the scenario (stepping order,
multirate periods) are not part of SSP 1.0 and are written as annotations only.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, tostring

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"}

__all__ = ["export_ssp"]


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def _value(v, typ):
    if typ == "Boolean":
        return "true" if v else "false"
    if typ == "Real":
        return repr(float(v))
    return str(v)


def parameter_values(scenario):
    """``[(component.variable, type, value)]``: every parameter and constant input of the scenario."""
    out = []
    for name, comp in scenario.components.items():
        for var, value in {**comp.parameters, **comp.inputs}.items():
            out.append((f"{name}.{var}", comp.variables[var].type, value))
    return out


def _ssv(scenario):
    root = Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": scenario.name})
    params = SubElement(root, _q("ssv", "Parameters"))
    for name, typ, value in parameter_values(scenario):
        p = SubElement(params, _q("ssv", "Parameter"), {"name": name})
        SubElement(p, _q("ssv", TYPES[typ]), {"value": _value(value, typ)})
    return root


def _ssd(scenario):
    root = Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": scenario.name})
    system = SubElement(root, _q("ssd", "System"), {"name": scenario.name, "description": scenario.description})
    SubElement(SubElement(system, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"),
               {"source": f"resources/{scenario.name}.ssv"})
    elements = SubElement(system, _q("ssd", "Elements"))
    connected = {(dst, dv) for _, _, dst, dv in scenario.connections}
    for name, comp in scenario.components.items():
        c = SubElement(elements, _q("ssd", "Component"),
                       {"name": name, "source": f"resources/{comp.fmu.name}", "type": "application/x-fmu-sharedlibrary"})
        connectors = SubElement(c, _q("ssd", "Connectors"))
        for var, v in comp.variables.items():
            # every output, and the inputs that a connection drives (a constant input is a
            # parameter value in the .ssv: an unconnected input connector would be wired to a
            # stale source by fmpy's SSP master, whose connection lookup assumes every input is used)
            if v.type in TYPES and (v.causality == "output" or (v.causality == "input" and (name, var) in connected)):
                conn = SubElement(connectors, _q("ssd", "Connector"), {"name": var, "kind": v.causality})
                SubElement(conn, _q("ssc", TYPES[v.type]))
    connections = SubElement(system, _q("ssd", "Connections"))
    for src, sv, dst, dv in scenario.connections:
        SubElement(connections, _q("ssd", "Connection"),
                   {"startElement": src, "startConnector": sv, "endElement": dst, "endConnector": dv})
    annotations = SubElement(system, _q("ssd", "Annotations"))
    a = SubElement(annotations, _q("ssc", "Annotation"), {"type": "org.ballbot-fmi.master"})
    SubElement(a, "Master", {"algorithm": scenario.algorithm, "step": repr(scenario.step),
                             "order": " ".join(scenario.components),
                             "periods": " ".join(f"{n}={c.period_steps * scenario.step!r}"
                                                 for n, c in scenario.components.items())})
    SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": repr(scenario.start), "stopTime": repr(scenario.stop)})
    return root


def export_ssp(scenario, out_path):
    """Write the SSP package of ``scenario`` (validated) to ``out_path``; returns the path."""
    from xml.etree import ElementTree
    for prefix, uri in NS.items():
        ElementTree.register_namespace(prefix, uri)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out_path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", tostring(_ssd(scenario), encoding="UTF-8", xml_declaration=True))
        z.writestr(f"resources/{scenario.name}.ssv", tostring(_ssv(scenario), encoding="UTF-8", xml_declaration=True))
        for fmu in sorted({c.fmu for c in scenario.components.values()}):
            z.write(fmu, f"resources/{fmu.name}")
    return out_path
