"""The three-Lag chain of tests/test_generic_ssp.py, written with the SSP features a test
needs: parameter units, connector units, connection transformations, FMUs whose
variables carry other units, and elements the reader must refuse."""

from __future__ import annotations

import math
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

H = 0.01  # base step
TICKS = {"Lag1": 1, "Lag2": 2, "Lag3": 1}
PAR = {"Lag1": (2.0, 0.05), "Lag2": (1.0, 0.1), "Lag3": (0.5, 0.03)}  # K, T (s)
N = 60

NS_DECL = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
           'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
           'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
           'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {ns} version="1.0" name="Chain">
  <ssd:System name="Chain">{system_connectors}
    <ssd:Elements>{components}{extra_elements}
    </ssd:Elements>
    <ssd:Connections>{connections}
    </ssd:Connections>{system_extra}
  </ssd:System>{units}
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.6">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.01"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""

COMPONENT = """
      <ssd:Component name="{name}" source="resources/{fmu}"{attrs}>
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real unit="{u_unit}"/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real unit="{y_unit}"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="resources/{name}.ssv"{binding_attrs}>{binding_body}
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
          <osp:StepSizeHint value="{step!r}"/>
        </ssc:Annotation></ssd:Annotations>
      </ssd:Component>"""

SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  version="1.0" name="initialValues">
  <ssv:Parameters>{params}
  </ssv:Parameters>{units}
</ssv:ParameterSet>
"""


def unit_xml(name: str, factor: float | None = None, offset: float | None = None,
             **exps: int) -> str:
    attrs = " ".join(f'{k}="{v}"' for k, v in exps.items())
    if factor is not None:
        attrs += f' factor="{factor!r}"'
    if offset is not None:
        attrs += f' offset="{offset!r}"'
    return f'<ssc:Unit name="{name}"><ssc:BaseUnit {attrs}/></ssc:Unit>'


def write_chain(folder: Path, lag_fmu: Path, *, params: dict | None = None,
                ssv_units: dict[str, str] | None = None, ssd_units: str = "",
                connector_units: dict[tuple[str, str], str] | None = None,
                fmus: dict[str, Path] | None = None,
                connection_body: dict[str, str] | None = None,
                connection_attrs: dict[str, str] | None = None,
                component_attrs: dict[str, str] | None = None,
                binding_attrs: dict[str, str] | None = None,
                binding_body: dict[str, str] | None = None,
                extra_elements: str = "", extra_connections: str = "",
                system_connectors: str = "", system_extra: str = "") -> Path:
    """The chain Lag1 -> Lag2 -> Lag3 in `folder`.  `params`: {component: {name: (value,
    unit or None)}} over the defaults (K, T in s, u); `connection_body` and
    `connection_attrs` keyed by the connection's end component ("Lag2", "Lag3")."""
    res = folder / "resources"
    res.mkdir(parents=True, exist_ok=True)
    shutil.copy2(lag_fmu, res / "Lag.fmu")
    fmus = fmus or {}
    for n, f in fmus.items():
        shutil.copy2(f, res / f"{n}.fmu")
    cu = connector_units or {}
    comps = "".join(COMPONENT.format(
        name=n, fmu=f"{n}.fmu" if n in fmus else "Lag.fmu", step=TICKS[n] * H,
        u_unit=cu.get((n, "u"), "1"), y_unit=cu.get((n, "y"), "1"),
        attrs=(component_attrs or {}).get(n, ""),
        binding_attrs=(binding_attrs or {}).get(n, ""),
        binding_body=(binding_body or {}).get(n, "")) for n in TICKS)
    cons = ""
    for a, b in (("Lag1", "Lag2"), ("Lag2", "Lag3")):
        attrs = (connection_attrs or {}).get(b, "")
        body = (connection_body or {}).get(b, "")
        head = (f'\n      <ssd:Connection startElement="{a}" startConnector="y" '
                f'endElement="{b}" endConnector="u"{attrs}')
        cons += f"{head}>{body}</ssd:Connection>" if body else f"{head}/>"
    cons += extra_connections
    units = f"\n  <ssd:Units>{ssd_units}</ssd:Units>" if ssd_units else ""
    (folder / "SystemStructure.ssd").write_text(SSD.format(
        ns=NS_DECL, components=comps, connections=cons, units=units,
        extra_elements=extra_elements, system_connectors=system_connectors,
        system_extra=system_extra))
    for n, (k, t) in PAR.items():
        values = {"K": (k, None), "T": (t, None), "u": (1.0 if n == "Lag1" else 0.0, None)}
        values.update((params or {}).get(n, {}))
        text = ""
        for name, (value, unit) in values.items():
            u = f' unit="{unit}"' if unit else ""
            text += (f'\n    <ssv:Parameter name="{name}"><ssv:Real value="{value!r}"{u}/>'
                     "</ssv:Parameter>")
        su = (ssv_units or {}).get(n, "")
        (res / f"{n}.ssv").write_text(SSV.format(
            params=text, units=f"\n  <ssv:Units>{su}</ssv:Units>" if su else ""))
    return folder


def lag_with_units(lag_fmu: Path, dest: Path, units: dict[str, str],
                   definitions: dict[str, dict[str, str]]) -> Path:
    """A copy of the Lag FMU whose variables carry other units (`units`: {variable:
    unit}) with these UnitDefinitions ({unit: BaseUnit attributes}); the binary is the
    same (it does not know units)."""
    with zipfile.ZipFile(lag_fmu) as z:
        files = {i.filename: z.read(i.filename) for i in z.infolist()}
    root = ET.fromstring(files["modelDescription.xml"])
    ud = root.find("UnitDefinitions")
    for name, attrs in definitions.items():
        u = ET.SubElement(ud, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", attrs)
    for sv in root.iter("ScalarVariable"):
        if sv.get("name") in units:
            sv[0].set("unit", units[sv.get("name")])
    files["modelDescription.xml"] = (b'<?xml version="1.0" encoding="UTF-8"?>\n'
                                     + ET.tostring(root))
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(name, data)
    return dest


def expected(rule: str, factor: float = 1.0, offset: float = 0.0,
             par: dict | None = None) -> np.ndarray:
    """Lag3.y at every tick under a transfer rule ("default" or "ecos"), by direct
    recursion, with Lag2.u = factor * Lag1.y + offset (also during initialization)."""
    par = par or PAR
    y = dict.fromkeys(TICKS, 0.0)
    u = {"Lag1": 1.0, "Lag2": factor * 0.0 + offset, "Lag3": 0.0}
    pub = dict(y)  # outputs at their last step end
    out = [0.0]
    for n in range(N):
        due = [c for c in TICKS if n % TICKS[c] == 0]
        for c in due:
            pub[c] = y[c]
        if n:
            src = pub if rule == "default" else y  # ecos: the latest computed outputs
            for c in (due if rule == "default" else TICKS):
                if c == "Lag2":
                    u["Lag2"] = factor * src["Lag1"] + offset
                if c == "Lag3":
                    u["Lag3"] = src["Lag2"]
        for c in due:
            k, t = par[c]
            dt = TICKS[c] * H
            y[c] = k * u[c] + (y[c] - k * u[c]) * math.exp(-dt / t)
        out.append(y["Lag3"] if (n + 1) % TICKS["Lag3"] == 0 else pub["Lag3"])
    return np.array(out)
