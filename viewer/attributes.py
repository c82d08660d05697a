"""The attribute editor's rows without a window: labels, units, values and where each value comes from.

The values and their sources come from
:func:`modan_usd.usd.attribute_edit.attribute_sources` (the viewer does not
import ``pxr``); edits go through
:func:`~modan_usd.usd.attribute_edit.set_link_attribute` into the edit
layer (see :meth:`modan_usd_viewer.state.Document.set_attribute`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

LABELS = {
    "modan:mass": ("mass", "kg"),
    "modan:centerOfMass": ("centre of mass", "m"),
    "modan:stiffnessWeight": ("stiffness weight", ""),
    "modan:importance": ("importance", ""),
    "modan:maxTorque": ("max torque", "N m"),
}
LIMIT_LABELS = {"rotX": "x", "rotY": "y", "rotZ": "z", "angle": "angle"}
KIND_COLORS = {
    "override": (1.0, 0.75, 0.3, 1.0),
    "preset": (0.55, 0.8, 1.0, 1.0),
    "character": (0.75, 0.75, 0.75, 1.0),
    "fallback": (0.5, 0.5, 0.5, 1.0),
}


@dataclass(frozen=True)
class AttributeRow:
    """One editable value of the selected link.

    Attributes:
        attr: USD attribute name (``modan:mass``, ``modan:limit:rotX:low``...).
        label: Text shown (``mass``, ``limit x low``).
        unit: Unit text (``kg``, ``m``, ``N m``, ``deg``, or empty).
        value: Composed value: a float, or a 3-tuple for the centre of mass.
        kind: ``override``, ``preset``, ``character`` or ``fallback``.
        layer: Path of the layer with the strongest opinion (empty for a fallback).
    """

    attr: str
    label: str
    unit: str
    value: Any
    kind: str
    layer: str

    @property
    def is_vector(self) -> bool:
        """The value is three numbers (the centre of mass)."""
        return isinstance(self.value, tuple)

    @property
    def can_revert(self) -> bool:
        """The edit layer holds this value (Revert shows the weaker opinion)."""
        return self.kind == "override"

    @property
    def source_text(self) -> str:
        """Short source text: ``preset (studio.usda)``."""
        name = os.path.basename(self.layer) if self.layer else ""
        return f"{self.kind} ({name})" if name else self.kind


def label_of(attr: str) -> tuple[str, str]:
    """``(label, unit)`` of an attribute name."""
    if attr in LABELS:
        return LABELS[attr]
    parts = attr.split(":")
    if len(parts) == 4 and parts[1] == "limit":
        return f"limit {LIMIT_LABELS.get(parts[2], parts[2])} {parts[3]}", "deg"
    return attr, ""


def editor_rows(sources: dict[str, dict[str, Any]]) -> list[AttributeRow]:
    """The editor's rows from ``attribute_sources`` output, in its order."""
    rows = []
    for attr, info in sources.items():
        label, unit = label_of(attr)
        rows.append(AttributeRow(attr, label, unit, info.get("value"), str(info.get("kind", "")),
                                 str(info.get("layer", ""))))
    return rows
