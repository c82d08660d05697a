"""Opening stages, creating edit layers and saving atomically.

The rules every command follows (``docs/cli.md``):

* ``-o PATH`` writes a new file and refuses to overwrite the input.
* ``--layer PATH`` receives a command's edits. A new PATH is created with the
  input's root layer as its sublayer, so opening PATH shows the result; an
  existing PATH gets the edits added (and the input sublayered if missing).
  The input's own layers are never changed.
* Every file is written to a temporary file in the same folder and renamed,
  so a failure leaves the previous file intact.
"""

from __future__ import annotations

import os
import re
import tempfile
import uuid
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom

from modan_usd.errors import InputError, StageError

USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")


def _check_usd_path(path: Path) -> None:
    if path.suffix.lower() not in USD_EXTENSIONS:
        raise InputError(f"'{path}' is not a USD file name; use one of {', '.join(USD_EXTENSIONS)}")


def tf_error_detail(exc: BaseException) -> str:
    """The reasons in a pxr error's text, without its source locations: one line for a message.

    A ``Tf.ErrorException`` reads ``Error in 'function' at line N in file F : 'reason'`` once per
    error, the root cause first (e.g. a parse error with its file, line and column) and USD's
    generic "Failed to open layer" last. The reasons are kept, the generic one only when alone.
    """
    found = re.findall(r"Error in '.*? : '(.*?)'\s*(?=Error in '|$)", str(exc), re.S)
    reasons = list(dict.fromkeys(" ".join(r.split()) for r in found if r.strip()))
    specific = [r for r in reasons if not r.startswith("Failed to open layer")]
    return "; ".join(specific or reasons) or " ".join(str(exc).split()) or type(exc).__name__


def open_layer(path: Path, what: str) -> Sdf.Layer:
    """``Sdf.Layer.FindOrOpen`` of an existing file, with one clear error when it cannot be read.

    Args:
        path: The layer file.
        what: How the message names it (e.g. ``"--layer 'edits.usda'"``).

    Raises:
        StageError: When the file is not a readable USD layer (the reason from USD included).
    """
    try:
        layer = Sdf.Layer.FindOrOpen(str(path.resolve()))
    except Exception as exc:  # pxr raises Tf.ErrorException (a parse error, a damaged crate file)
        raise StageError(f"{what} exists but is not a readable USD layer: {tf_error_detail(exc)}") from None
    if layer is None:
        raise StageError(f"{what} exists but is not a readable USD layer")
    return layer


def open_stage(path: str | os.PathLike[str]) -> Usd.Stage:
    """Open a USD stage for reading, with one clear error for any failure.

    Args:
        path: A ``.usd``, ``.usda``, ``.usdc`` or ``.usdz`` file.

    Returns:
        The opened stage.

    Raises:
        StageError: When the file is missing, not USD, or fails to open.
    """
    path = Path(path)
    if not path.exists():
        raise StageError(f"'{path}' does not exist")
    if path.is_dir():
        raise StageError(f"'{path}' is a folder, not a USD file")
    _check_usd_path(path)
    try:
        stage = Usd.Stage.Open(str(path.resolve()), Usd.Stage.LoadAll)
    except Exception as exc:  # pxr raises Tf.ErrorException with a multi-line text
        raise StageError(f"'{path}' is not a readable USD file: {tf_error_detail(exc)}") from None
    if stage is None:
        raise StageError(f"'{path}' is not a readable USD file")
    return stage


def new_stage(*, up_axis: str = "Y", meters_per_unit: float = 1.0, time_codes_per_second: float = 30.0) -> Usd.Stage:
    """An in-memory stage with MODAN's default metadata (metres, kilograms, Y up)."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    stage.SetMetadata("kilogramsPerUnit", 1.0)
    stage.SetTimeCodesPerSecond(time_codes_per_second)
    stage.SetFramesPerSecond(time_codes_per_second)
    return stage


def refuse_input_overwrite(output: str | os.PathLike[str], *inputs: str | os.PathLike[str]) -> Path:
    """Check an ``-o`` path: a USD name, a writable folder, and not one of the inputs.

    Returns:
        The output path.
    """
    out = Path(output)
    _check_usd_path(out)
    for inp in inputs:
        if Path(inp).exists() and out.exists() and out.resolve() == Path(inp).resolve():
            raise InputError(f"-o '{out}' is the input file; choose another output (inputs are never overwritten)")
    folder = out.resolve().parent
    if not folder.is_dir():
        raise InputError(f"cannot write '{out}': folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"cannot write '{out}': folder '{folder}' is not writable")
    return out


def save_layer_atomic(layer: Sdf.Layer, path: str | os.PathLike[str]) -> Path:
    """Write a layer to ``path`` through a temporary file and a rename.

    Works for ``.usda`` and ``.usdc`` alike (a ``.usdc`` saved in place grows
    and is not atomic; exporting a fresh file avoids both).

    Args:
        layer: The layer to write.
        path: Destination file.

    Returns:
        The destination path.
    """
    path = Path(path).resolve()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        if not layer.Export(tmp):
            raise StageError(f"could not write '{path}'")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
        os.replace(tmp, path)
        registered = Sdf.Layer.Find(str(path))
        if registered is not None:  # keep layers open in this process in step with the file
            registered.Reload(True)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_stage_as(stage: Usd.Stage, path: str | os.PathLike[str]) -> Path:
    """Write an in-memory stage's root layer to a new file atomically."""
    return save_layer_atomic(stage.GetRootLayer(), path)


def open_edit_stage(input_path: str | os.PathLike[str], layer_path: str | os.PathLike[str], *,
                    require_writable: bool = True) -> Usd.Stage:
    """A stage whose root (edit target) is the ``--layer`` file, composing the input under it.

    The layer is created in memory when missing (nothing touches the disk
    until :func:`save_edit_layer`).

    Args:
        input_path: The stage the user gave.
        layer_path: The layer that receives the edits.
        require_writable: Refuse a layer folder that is not writable (the viewer opens it anyway and asks
            for another path on save).

    Returns:
        A stage on the edit layer; its edit target is that layer.
    """
    input_path = Path(input_path).resolve()
    layer_path = Path(layer_path)
    _check_usd_path(layer_path)
    if layer_path.suffix.lower() == ".usdz":
        raise InputError(f"--layer '{layer_path}' cannot be a .usdz package; use .usda or .usdc")
    if layer_path.exists() and layer_path.resolve() == input_path:
        raise InputError(f"--layer '{layer_path}' is the input file; edits never go into the input's layers")
    source = open_stage(input_path)  # same error messages as every command
    folder = layer_path.resolve().parent
    if not folder.is_dir() or (require_writable and not os.access(folder, os.W_OK)):
        raise InputError(f"cannot write --layer '{layer_path}': folder '{folder}' does not exist or is not writable")
    relative = os.path.relpath(input_path, folder)
    if layer_path.exists():
        layer = open_layer(layer_path, f"--layer '{layer_path}'")
        if not any(Path(layer.ComputeAbsolutePath(p)).resolve() == input_path for p in layer.subLayerPaths):
            layer.subLayerPaths.append(relative)
    else:
        # in memory only, with an identifier in the layer's folder so relative sublayer paths resolve;
        # a unique name keeps the layer registry free of a stale entry for the real path
        anchor = folder / f".{layer_path.stem}.{uuid.uuid4().hex}{layer_path.suffix}"
        layer = Sdf.Layer.New(Sdf.FileFormat.FindByExtension(layer_path.suffix.lstrip(".")), str(anchor))
        layer.subLayerPaths.append(relative)
    stage = Usd.Stage.Open(layer)
    stage.SetEditTarget(stage.GetRootLayer())
    _copy_metadata(source, stage)
    return stage


def _copy_metadata(source: Usd.Stage, target: Usd.Stage) -> None:
    """Carry the layer-level metadata USD does not compose through sublayers."""
    src, dst = source.GetRootLayer(), target.GetRootLayer()
    for key in ("upAxis", "metersPerUnit", "kilogramsPerUnit", "timeCodesPerSecond", "framesPerSecond",
                "startTimeCode", "endTimeCode", "defaultPrim"):
        if src.pseudoRoot.HasInfo(key) and not dst.pseudoRoot.HasInfo(key):
            dst.pseudoRoot.SetInfo(key, src.pseudoRoot.GetInfo(key))


def save_edit_layer(stage: Usd.Stage, layer_path: str | os.PathLike[str], input_path: str | os.PathLike[str]) -> Path:
    """Save the edit layer of :func:`open_edit_stage` to ``layer_path`` atomically.

    Args:
        stage: The stage returned by :func:`open_edit_stage`.
        layer_path: The ``--layer`` path.
        input_path: The input stage (kept for symmetry with the opening call).

    Returns:
        The written path.
    """
    del input_path
    return save_layer_atomic(stage.GetRootLayer(), layer_path)


def stage_meters_per_unit(stage: Usd.Stage) -> float:
    """The stage's ``metersPerUnit`` (1 cm stage: 0.01)."""
    return float(UsdGeom.GetStageMetersPerUnit(stage))
