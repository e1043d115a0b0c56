"""SI unit definitions for modelDescription.xml (FMI 2.0 <UnitDefinitions>).

Every unit an FMU's variable table uses must be listed here, with its exponents of the
SI base units, so tools that check units (and fmpy validate) can relate them.
"""

from __future__ import annotations

from typing import Iterable
from xml.etree.ElementTree import Element, SubElement

# unit name -> exponents of the SI base units (and rad, which FMI lists as a base unit)
SI_EXPONENTS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "rad": {"rad": 1},
    "A": {"A": 1},
    "K": {"K": 1},
    "degC": {"K": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "m.s": {"m": 1, "s": 1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "1/m": {"m": -1},
    "rad/m": {"rad": 1, "m": -1},
    "rad/(m.s)": {"rad": 1, "m": -1, "s": -1},
    "rad.s/m": {"rad": 1, "s": 1, "m": -1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "Hz": {"s": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "N/rad": {"kg": 1, "m": 1, "s": -2, "rad": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "A/rad": {"A": 1, "rad": -1},
    "A.s/m": {"A": 1, "s": 1, "m": -1},
    "V/A": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "V/(A.s)": {"kg": 1, "m": 2, "s": -4, "A": -2},
    "A/(m/s)": {"A": 1, "s": 1, "m": -1},
    "A/(rad.s)": {"A": 1, "rad": -1, "s": -1},
    "1/m2": {"m": -2},
    "1/rad2": {"rad": -2},
}
# kelvin offset so degC is related correctly
_OFFSETS = {"degC": 273.15}


def unit_definitions_xml(units: Iterable[str]) -> Element | None:
    """The <UnitDefinitions> element for the given unit names, or None if there are none."""
    names = sorted(set(units))
    if not names:
        return None
    unknown = [name for name in names if name not in SI_EXPONENTS]
    if unknown:
        raise ValueError(f"unit(s) {unknown} missing from forklift_cosim.fmus.units.SI_EXPONENTS")
    root = Element("UnitDefinitions")
    for name in names:
        unit = SubElement(root, "Unit", name=name)
        attrib = {key: str(value) for key, value in SI_EXPONENTS[name].items()}
        if name in _OFFSETS:
            attrib["offset"] = str(_OFFSETS[name])
        SubElement(unit, "BaseUnit", attrib)
    return root
