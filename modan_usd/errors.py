"""One exception hierarchy for every user-facing failure.

The CLI turns a :class:`ModanError` into one line on stderr and exit code 2
(bad usage or input); anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class ModanError(Exception):
    """Base of every error a user can cause and fix."""


class SchemaRegistrationError(ModanError):
    """The Modan USD schemas could not be registered."""


class InputError(ModanError):
    """A file, name or number given by the user is not usable."""


class StageError(InputError):
    """A USD stage is missing, unreadable, or lacks a character."""


class CharacterError(InputError):
    """A character description is inconsistent (unknown or duplicate names...)."""


class SolverError(ModanError):
    """A solver was given conditions it cannot even start on."""


def unknown_name(kind: str, name: str, choices: list[str] | tuple[str, ...]) -> InputError:
    """Build the standard "x does not exist; valid: ..." error.

    Args:
        kind: What was looked up, e.g. ``"link"``.
        name: The name the user gave.
        choices: The valid names.

    Returns:
        An :class:`InputError` whose message lists the valid choices.
    """
    listed = ", ".join(choices) if choices else "(none)"
    return InputError(f"{kind} '{name}' does not exist; {kind}s are: {listed}")
