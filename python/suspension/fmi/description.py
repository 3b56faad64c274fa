"""``modelDescription.xml`` of an FMU (FMI 2.0 co-simulation), from the compiled core's table.

The variables, their value references, causality, variability, units and start values come
from rust/fmu.rs (``_core.fmu_description``), which the FMU's binary also serves: the
description and the binary cannot disagree. This module adds what the standard asks around
them (units, log categories, the default experiment, the model structure) and the
certificate of the design (docs/fmi.md sec. 3).
"""

from __future__ import annotations

import datetime as _dt
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["model_description", "LOG_CATEGORIES"]

#: The log categories the binary uses (rust/fmi2.rs).
LOG_CATEGORIES = ("logStatusWarning", "logStatusError", "logStatusFatal")

# SI base-unit exponents of the units that have them (FMI 2.0 BaseUnit); the others (sqrt(Pa)
# and its products) are declared by name only, which the standard allows.
_BASE: dict[str, dict[str, int]] = {
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N/m5": {"kg": 1, "m": -4, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m2": {"m": 2},
    "1": {},
}


def _fmt(x: float) -> str:
    return repr(float(x))


def model_description(
    *,
    model_name: str,
    model_identifier: str,
    guid: str,
    description: str,
    variables: Sequence[tuple[Any, ...]],
    step_size: float,
    stop_time: float,
    annotations: Mapping[str, str],
) -> bytes:
    """The XML text of ``modelDescription.xml``.

    Parameters
    ----------
    model_name, model_identifier : str
        The model's name, and the binary's file name without extension.
    guid : str
        The FMU's GUID (rust/fmu.rs ``guid``).
    description : str
        One paragraph: what the FMU is and what its certificate says.
    variables : sequence of tuple
        ``_core.fmu_description``'s rows: (name, vr, type, causality, variability, start, unit,
        description).
    step_size, stop_time : float
        The default experiment [s].
    annotations : mapping of str to str
        Tool-specific facts (the certificate, the design's checksum), written as the
        attributes of ``VendorAnnotations/Tool[@name="suspension"]/Certificate``.

    Returns
    -------
    bytes
        UTF-8 XML.
    """
    from .._version import __version__

    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    root = ET.Element(
        "fmiModelDescription",
        fmiVersion="2.0",
        modelName=model_name,
        guid=guid,
        description=description,
        generationTool=f"suspension {__version__}",
        generationDateAndTime=now,
        variableNamingConvention="flat",
        numberOfEventIndicators="0",
    )
    ET.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=model_identifier,
        canHandleVariableCommunicationStepSize="true",
        canInterpolateInputs="false",
        maxOutputDerivativeOrder="0",
        canRunAsynchronuously="false",
        canBeInstantiatedOnlyOncePerProcess="false",
        canNotUseMemoryManagementFunctions="true",
        canGetAndSetFMUstate="false",
        canSerializeFMUstate="false",
        providesDirectionalDerivative="false",
    )
    units = sorted({v[6] for v in variables if v[6]})
    ud = ET.SubElement(root, "UnitDefinitions")
    for u in units:
        e = ET.SubElement(ud, "Unit", name=u)
        if u in _BASE:
            ET.SubElement(e, "BaseUnit", attrib={k: str(p) for k, p in _BASE[u].items()})
    lc = ET.SubElement(root, "LogCategories")
    for c in LOG_CATEGORIES:
        ET.SubElement(lc, "Category", name=c)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=_fmt(stop_time), stepSize=_fmt(step_size))
    va = ET.SubElement(root, "VendorAnnotations")
    tool = ET.SubElement(va, "Tool", name="suspension")
    # The schema allows one element inside a Tool: the facts are its attributes.
    ET.SubElement(tool, "Certificate", attrib={k: str(v) for k, v in annotations.items()})
    mv = ET.SubElement(root, "ModelVariables")
    outputs = []
    for i, (name, vr, ty, causality, variability, start, unit, desc) in enumerate(variables, start=1):
        sv = ET.SubElement(
            mv,
            "ScalarVariable",
            name=name,
            valueReference=str(vr),
            description=desc,
            causality=causality,
            variability=variability,
        )
        if causality == "parameter":
            sv.set("initial", "exact")
        attrs: dict[str, str] = {}
        if start is not None:
            attrs["start"] = ("true" if start else "false") if ty == "Boolean" else _fmt(start)
        if unit and ty == "Real":
            attrs["unit"] = unit
        ET.SubElement(sv, ty, attrib=attrs)
        if causality == "output":
            outputs.append(i)
    ms = ET.SubElement(root, "ModelStructure")
    for tag in ("Outputs", "InitialUnknowns"):
        e = ET.SubElement(ms, tag)
        for i in outputs:
            ET.SubElement(e, "Unknown", index=str(i))
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
