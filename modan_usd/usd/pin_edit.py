"""The pins a viewer edits: read a stage's posing pins, author a pin's priority, add a pin.

Pins are ``ModanPin`` prims under ``<SkelRoot>/Pins`` (``annotations_io``);
the viewer holds the posing pins (kind ``pin``) of the stage while dragging,
writes a changed ``modan:level`` / ``modan:importance`` and the pins the
animator keeps into the stage's edit target (its layer), never into the
input's layers.
"""

from __future__ import annotations

import math

from pxr import Sdf, Usd

from modan_usd.character.annotations import StoredPin
from modan_usd.character.model import Character
from modan_usd.errors import InputError, unknown_name
from modan_usd.usd.annotations_io import read_pins, write_pins
from modan_usd.usd.character_reader import find_skel_root

F = Sdf.ValueTypeNames
MAX_LEVEL = 9


def check_priority(level: object, importance: object) -> tuple[int, float]:
    """A pin's priority level (an integer 0..9, 0 the highest) and importance (a finite number >= 0).

    Raises:
        InputError: Otherwise.
    """
    try:
        lvl, imp = int(level), float(importance)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"pin level {level!r} / importance {importance!r} must be numbers") from None
    if lvl != float(level) or not 0 <= lvl <= MAX_LEVEL:  # type: ignore[arg-type]
        raise InputError(f"pin level must be a whole number 0..{MAX_LEVEL} (0 is the highest), not {level!r}")
    if not math.isfinite(imp) or imp < 0:
        raise InputError(f"pin importance must be a finite number >= 0, not {importance!r}")
    return lvl, imp


def posing_pins(stage: Usd.Stage) -> list[StoredPin]:
    """The stage's posing pins (``ModanPin`` of kind ``pin``), in prim order."""
    return [p for p in read_pins(stage, find_skel_root(stage)) if p.kind == "pin"]


def set_pin_priority(stage: Usd.Stage, pin_name: str, level: object, importance: object) -> tuple[int, float]:
    """Author a pin's ``modan:level`` and ``modan:importance`` into the stage's edit target (validated first).

    Returns:
        The written ``(level, importance)``.

    Raises:
        InputError: A bad value or an unknown pin (nothing is written).
    """
    lvl, imp = check_priority(level, importance)
    root = find_skel_root(stage)
    prim = (
        stage.GetPrimAtPath(root.GetPath().AppendPath(f"Pins/{pin_name}"))
        if Sdf.Path.IsValidIdentifier(pin_name)
        else None
    )
    if not prim or prim.GetTypeName() != "ModanPin":
        raise unknown_name("pin", pin_name, [p.name for p in read_pins(stage, root)])
    uniform = Sdf.VariabilityUniform
    prim.CreateAttribute("modan:level", F.Int, False, uniform).Set(lvl)
    prim.CreateAttribute("modan:importance", F.Float, False, uniform).Set(imp)
    return lvl, imp


def add_posing_pin(stage: Usd.Stage, character: Character, link: str, level: object = 0,
                   importance: object = 1.0) -> StoredPin:
    """Author a posing pin on a link into the stage's edit target: the whole link, at every time, no target.

    Without a target the pin holds the link where it is at the frame a tool
    poses (``modan pose``, the viewer's drag). Its prim is ``<link>Pin`` (``<link>Pin2``... when taken).

    Returns:
        The pin as read back from the stage.

    Raises:
        InputError: A bad level or importance, or an unknown link (nothing is written).
    """
    lvl, imp = check_priority(level, importance)
    character.index(link)  # unknown names: one clear error listing the links
    root = find_skel_root(stage)
    taken = {p.name for p in read_pins(stage, root)}
    name, n = f"{link}Pin", 1
    while name in taken:
        n += 1
        name = f"{link}Pin{n}"
    write_pins(stage, root, character, [StoredPin(name=name, link=link, importance=imp, level=lvl)])
    return next(p for p in read_pins(stage, root) if p.name == name)
