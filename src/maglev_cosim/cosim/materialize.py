"""An SSP folder that is a system with overrides applied, for engines that only read files.

Generic: assumes nothing about the components.  May import the standard library and
the rest of ``maglev_cosim.cosim``.
"""

from __future__ import annotations

import copy
import shutil
from pathlib import Path
from xml.etree import ElementTree as ET

from ..errors import SspError
from .ssp import NS, OSP_ANNOTATION, SSD_NAME, System, num, osp_annotation, pretty, q, read


def materialize(source: System | str | Path, dest: Path,
                parameters: dict[str, object] | None = None,
                step_sizes: dict[str, float] | None = None, base_step: float | None = None,
                replace: dict[str, str | Path] | None = None,
                parameter_set_name: str | None = None) -> Path:
    """Write an SSP folder that is `source` with overrides applied, for engines that only
    read files: parameter values ("Component.variable") go into each component's .ssv,
    step sizes into its osp:StepSizeHint, replacements into its source, the base step
    into the osp:FixedStepAlgorithm.  Returns the folder."""
    system = source if isinstance(source, System) else read(source)
    dest = Path(dest)
    (dest / "resources").mkdir(parents=True, exist_ok=True)
    top = copy.deepcopy(system.document.getroot())
    params: dict[str, dict[str, object]] = {n: dict(c.parameters)
                                            for n, c in system.components.items()}
    for key, value in (parameters or {}).items():
        comp, _, var = key.partition(".")
        if comp not in params:
            raise SspError(f"override {key}: no component {comp!r}")
        params[comp][var] = value
    set_name = parameter_set_name or top.get("name") or "parameters"
    sys_binds = top.find("ssd:System/ssd:ParameterBindings", NS)
    if sys_binds is not None:  # their values are in the components' sets below
        top.find("ssd:System", NS).remove(sys_binds)
    for el in top.find("ssd:System/ssd:Elements", NS):
        name = el.get("name")
        comp = system.components[name]
        fmu = Path((replace or {}).get(name, comp.source)).resolve()
        target = dest / "resources" / f"{name}.fmu"
        shutil.copy2(fmu, target)  # a copy: `source` may be a temporary extraction
        el.set("source", f"resources/{name}.fmu")
        binds = el.find("ssd:ParameterBindings", NS)
        if binds is not None:
            el.remove(binds)
        if params[name]:
            ps = ET.Element(q("ssv:ParameterSet"), version="1.0", name=set_name)
            pe = ET.SubElement(ps, q("ssv:Parameters"))
            for var, value in params[name].items():
                p = ET.SubElement(pe, q("ssv:Parameter"), name=var)
                typ = comp.parameter_types.get(var) or (
                    "Boolean" if isinstance(value, bool) else
                    "Real" if isinstance(value, (int, float)) else "String")
                if typ == "Boolean":
                    text = str(bool(value)).lower()
                elif typ in ("Integer", "Enumeration"):
                    text = str(int(value))
                elif typ == "Real":
                    text = num(value)
                else:
                    text = str(value)
                ET.SubElement(p, q(f"ssv:{typ}"), value=text)
            (dest / "resources" / f"{name}.ssv").write_bytes(pretty(ps))
            binds = ET.Element(q("ssd:ParameterBindings"))
            ET.SubElement(binds, q("ssd:ParameterBinding"), source=f"resources/{name}.ssv")
            # ParameterBindings come after Connectors (and ElementGeometry)
            pos = [k for k, child in enumerate(el)
                   if child.tag in (q("ssd:Connectors"), q("ssd:ElementGeometry"))]
            el.insert(pos[-1] + 1 if pos else 0, binds)
        if name in (step_sizes or {}):
            hint = el.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                           "/osp:StepSizeHint", NS)
            if hint is None:
                hint = ET.SubElement(osp_annotation(el), q("osp:StepSizeHint"))
            hint.set("value", num(step_sizes[name]))
    if base_step is not None:
        exp = top.find("ssd:DefaultExperiment", NS)
        if exp is None:
            exp = ET.SubElement(top, q("ssd:DefaultExperiment"), startTime="0.0")
        fs = exp.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                      "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if fs is None:
            alg = ET.SubElement(osp_annotation(exp), q("osp:Algorithm"))
            fs = ET.SubElement(alg, q("osp:FixedStepAlgorithm"))
        fs.set("baseStepSize", num(base_step))
    (dest / SSD_NAME).write_bytes(pretty(top))
    read(dest)  # what was written must be a valid, runnable system
    return dest
