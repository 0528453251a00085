"""The EMS vehicle's SSP, written from the declarations: ``ssp/`` and the packed ``.ssp``.

``SystemStructure.ssd`` and one parameter set (``.ssv``) per component, in the form
the OSP tools (libcosim, ecos) accept (see `maglev_cosim.cosim.ssp`).
"""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree as ET

from ..archive import write_zip
from ..cosim.ssp import SSD_NAME, num, osp_annotation, pretty, q, units_element
from ..errors import SspError
from ..model.declaration import BlockInterface
from ..model.units import base_units
from .system import (
    BASE_STEP,
    BLOCKS,
    CONNECTIONS,
    PARAMETER_SET_NAME,
    STEP_SIZES,
    STOP_TIME,
    SYSTEM_NAME,
)


def _units(names: set[str]) -> dict[str, dict[str, int]]:
    return {n: base_units(n) for n in names}


def parameter_set(block: BlockInterface, name: str = PARAMETER_SET_NAME) -> bytes:
    """The .ssv with every parameter of `block` at its start value."""
    root = ET.Element(q("ssv:ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, q("ssv:Parameters"))
    used = set()
    for v in block.parameters:
        p = ET.SubElement(params, q("ssv:Parameter"), name=v.name, description=v.description)
        if v.type == "Integer":
            ET.SubElement(p, q("ssv:Integer"), value=str(int(v.start)))
        else:
            ET.SubElement(p, q("ssv:Real"), value=num(v.start), unit=v.unit)
            used.add(v.unit)
    units_element(root, "ssv:Units", _units(used))
    return pretty(root)


def system_description() -> bytes:
    """SystemStructure.ssd of the EMS vehicle, from the declarations."""
    root = ET.Element(q("ssd:SystemStructureDescription"), version="1.0", name=SYSTEM_NAME,
                      description="EMS maglev vehicle: plant, decoupled PID controller and "
                                  "current loop, multi-rate (the paper's dSPACE/DSP split)")
    system = ET.SubElement(root, q("ssd:System"), name=SYSTEM_NAME)
    elements = ET.SubElement(system, q("ssd:Elements"))
    used: set[str] = set()
    for name, block in BLOCKS.items():
        comp = ET.SubElement(elements, q("ssd:Component"), name=name,
                             type="application/x-fmu-sharedlibrary",
                             source=f"resources/{name}.fmu")
        conns = ET.SubElement(comp, q("ssd:Connectors"))
        itf = block.interface
        for v in itf.inputs + itf.outputs:
            c = ET.SubElement(conns, q("ssd:Connector"), name=v.name, kind=v.causality)
            if v.type == "Integer":
                ET.SubElement(c, q("ssc:Integer"))
            else:
                ET.SubElement(c, q("ssc:Real"), unit=v.unit)
                used.add(v.unit)
        binds = ET.SubElement(comp, q("ssd:ParameterBindings"))
        ET.SubElement(binds, q("ssd:ParameterBinding"),
                      source=f"resources/{block.parameter_set}.ssv")
        ET.SubElement(osp_annotation(comp), q("osp:StepSizeHint"), value=num(STEP_SIZES[name]))
    connections = ET.SubElement(system, q("ssd:Connections"))
    for src, so, dst, di in CONNECTIONS:
        ET.SubElement(connections, q("ssd:Connection"), startElement=src, startConnector=so,
                      endElement=dst, endConnector=di)
    units_element(root, "ssd:Units", _units(used))
    exp = ET.SubElement(root, q("ssd:DefaultExperiment"), startTime="0.0",
                        stopTime=num(STOP_TIME))
    alg = ET.SubElement(osp_annotation(exp), q("osp:Algorithm"))
    ET.SubElement(alg, q("osp:FixedStepAlgorithm"), baseStepSize=num(BASE_STEP))
    return pretty(root)


def write_sources(folder: Path) -> list[Path]:
    """Write SystemStructure.ssd and resources/*.ssv (the FMUs are added when packing)."""
    folder = Path(folder)
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    out = [folder / SSD_NAME]
    out[0].write_bytes(system_description())
    for block in BLOCKS.values():
        path = folder / "resources" / f"{block.parameter_set}.ssv"
        path.write_bytes(parameter_set(block.interface))
        out.append(path)
    return out


def pack(source_folder: Path, fmu_dir: Path, archive: Path) -> Path:
    """<archive>.ssp: the SSD at the root, FMUs and .ssv files under resources/."""
    source_folder, fmu_dir = Path(source_folder), Path(fmu_dir)
    entries = [(SSD_NAME, (source_folder / SSD_NAME).read_bytes())]
    entries += [(f"resources/{f.name}", f.read_bytes())
                for f in sorted((source_folder / "resources").glob("*.ssv"))]
    for comp in BLOCKS:
        fmu = fmu_dir / f"{comp}.fmu"
        if not fmu.exists():
            raise SspError(f"component {comp}: FMU {fmu} not built")
        entries.append((f"resources/{comp}.fmu", fmu.read_bytes()))
    return write_zip(Path(archive), entries)
