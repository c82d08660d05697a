"""Whether the edit layer can be written, and checks of another path for it (a "save as"), without a window.

A layer is *read-only* when its file or its folder denies writing: by the
operating system's answer (``os.access``) or by its permission bits (no
write bit at all, which a superuser's ``os.access`` ignores). The viewer
then opens anyway, says so, and Save asks for another path
(``docs/viewer.md``, *Saving*).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from modan_usd.errors import InputError

USD_LAYER_EXTENSIONS = (".usda", ".usdc", ".usd")


def _denied(path: Path) -> bool:
    try:
        mode = path.stat().st_mode
    except OSError:
        return True
    return not os.access(path, os.W_OK) or not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)


def write_problem(layer_path: str | os.PathLike[str]) -> str | None:
    """Why the layer cannot be written, or None when it can."""
    path = Path(layer_path)
    folder = path.resolve().parent
    if path.exists() and _denied(path):
        return f"the layer '{path}' is read-only"
    if not folder.is_dir():
        return f"the layer's folder '{folder}' does not exist"
    if _denied(folder):
        return f"the layer's folder '{folder}' is not writable"
    return None


def suggest_path(layer_path: str | os.PathLike[str]) -> Path:
    """A writable place for the layer: the working folder, else the home folder, under the same name."""
    name = Path(layer_path).name
    for folder in (Path.cwd(), Path.home()):
        if folder.is_dir() and not _denied(folder):
            candidate = folder / name
            if not candidate.exists() or not _denied(candidate):
                return candidate
    return Path.home() / name


def check_save_path(path: str | os.PathLike[str], stage_path: str | os.PathLike[str]) -> Path:
    """Check another path for the layer.

    Returns:
        The path.

    Raises:
        InputError: Empty, not a USD layer name, the input stage itself, or not writable (says why).
    """
    text = str(path).strip()
    if not text:
        raise InputError("type a path for the layer")
    out = Path(text).expanduser()
    if out.is_dir():
        raise InputError(f"'{out}' is a folder; add a file name such as {out / 'edits.usda'}")
    if out.suffix.lower() not in USD_LAYER_EXTENSIONS:
        raise InputError(f"'{out}' is not a USD layer name; use one of {', '.join(USD_LAYER_EXTENSIONS)}")
    if out.exists() and out.resolve() == Path(stage_path).resolve():
        raise InputError(f"'{out}' is the input stage; edits never go into the input's layers")
    problem = write_problem(out)
    if problem:
        raise InputError(f"cannot save there: {problem}")
    return out
