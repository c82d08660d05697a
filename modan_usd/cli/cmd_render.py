"""``modan render``: playblast a stage's characters to image files (offscreen, no display needed).

Everything is checked before the first frame renders (output name and
folder, stage, frame range, camera, overlays), so a bad input costs one line
and exit code 2 and writes nothing; a failure while writing removes every file
the run wrote. The renderer lives in ``modan_usd_viewer`` (the ``[viewer]``
extra) and is imported only when this command runs.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from modan_usd.cli.common import add_json, emit, positive_float
from modan_usd.errors import InputError

INSTALL_HINT = "pip install 'modan-usd[viewer]' (moderngl, OpenImageIO, imgui-bundle)"
MAX_SIZE = 16384
MSAA_SAMPLES = (1, 2, 4, 8, 16)  # what GL drivers take for a multisampled framebuffer


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``render`` subcommand."""
    p = sub.add_parser("render", help="render frames of a stage to EXR/PNG files (playblast, motion blur)",
                       description="Render a stage's characters offscreen with moderngl and write one image per "
                                   "frame with OpenImageIO: EXR (linear half float, frame/time code/camera "
                                   "metadata) or PNG/JPEG/TIFF (sRGB 8-bit), chosen by the extension.")
    p.add_argument("stage", metavar="STAGE", help="a .usd/.usda/.usdc/.usdz stage")
    p.add_argument("-o", "--output", required=True, metavar="OUT/frame.####.exr",
                   help="output files; '#'s become the zero-padded frame number")
    p.add_argument("--frames", metavar="A:B", help="inclusive frame range, or one frame (default: the stage's)")
    p.add_argument("--size", default="1280x720", metavar="WxH", help="image size in pixels (default 1280x720)")
    p.add_argument("--camera", metavar="PRIM", help="a UsdGeom.Camera prim (default: frame the characters)")
    p.add_argument("--motion-blur", type=int, default=1, metavar="SAMPLES",
                   help="renders averaged per frame across the shutter (1: no blur)")
    p.add_argument("--shutter", type=positive_float, default=0.5, metavar="FRACTION",
                   help="shutter interval in frames, centred on each frame (0.5: 180-degree shutter)")
    p.add_argument("--contact-sheet", metavar="PATH.png", help="also write a contact sheet of up to 12 frames")
    p.add_argument("--sheet-frames", metavar="A,B,...", help="frames on the contact sheet")
    p.add_argument("--overlays", default="", metavar="LIST",
                   help="comma list of joints, com, contacts, pins, trails, ghosts")
    p.add_argument("--trail-joints", metavar="NAMES", help="joints the trails follow (default: the leaf joints)")
    p.add_argument("--msaa", type=int, default=1, metavar="N", help="multisample anti-aliasing samples (1: off)")
    p.add_argument("--no-grid", action="store_true", help="leave out the ground grid")
    add_json(p)
    p.set_defaults(func=run)


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` to positive integers."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text or "")
    if not match:
        raise InputError(f"--size '{text}' must look like 1280x720")
    w, h = int(match.group(1)), int(match.group(2))
    if not (0 < w <= MAX_SIZE and 0 < h <= MAX_SIZE):
        raise InputError(f"--size {w}x{h} must be between 1x1 and {MAX_SIZE}x{MAX_SIZE}")
    return w, h


def parse_frames(text: str | None, start: float, end: float) -> list[int]:
    """Frames ``A:B`` (inclusive) or ``A``, checked against the stage's range ``start..end``."""
    first, last = math.ceil(start - 1e-9), math.floor(end + 1e-9)
    if text is None:
        return list(range(first, max(first, last) + 1))
    match = re.fullmatch(r"\s*(-?\d+)\s*(?::\s*(-?\d+)\s*)?", text)
    if not match:
        raise InputError(f"--frames '{text}' must look like A:B or A (whole frame numbers)")
    a = int(match.group(1))
    b = int(match.group(2)) if match.group(2) is not None else a
    if b < a:
        raise InputError(f"--frames {a}:{b} ends before it starts")
    if a < first or b > max(first, last):
        raise InputError(f"--frames {a}:{b} is outside the stage's frame range {first}:{max(first, last)}")
    return list(range(a, b + 1))


def check_writable(path: Path, what: str) -> None:
    """The folder of ``path`` exists and accepts a new file (probed, so it also holds for root)."""
    folder = path.resolve().parent
    if not folder.is_dir():
        raise InputError(f"cannot write {what} '{path}': folder '{folder}' does not exist")
    try:
        fd, probe = tempfile.mkstemp(prefix=".modan-render-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"cannot write {what} '{path}': folder '{folder}' is not writable "
                         f"({exc.strerror or exc})") from None


def _viewer() -> Any:
    try:
        from modan_usd_viewer import playblast
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        raise InputError(f"modan render needs the viewer extra ('{missing}' is not installed): "
                         f"{INSTALL_HINT}") from None
    return playblast


def run(args: argparse.Namespace) -> int:
    """Check every input, then render and write the frames."""
    payload = render_stage(
        args.stage, args.output, frames=args.frames, size=parse_size(args.size), camera=args.camera,
        motion_blur=args.motion_blur, shutter=args.shutter, contact_sheet=args.contact_sheet,
        sheet_frames=_parse_list(args.sheet_frames, "--sheet-frames"), overlays=args.overlays,
        trail_joints=args.trail_joints, msaa=args.msaa, grid=not args.no_grid, progress=True)
    first, last = payload["frames"]
    noun = "frame" if payload["count"] == 1 else "frames"
    text = (f"wrote {payload['count']} {noun} {first}..{last} to {Path(payload['files'][0]).parent} "
            f"({payload['size'][0]}x{payload['size'][1]}, camera {payload['camera']}, "
            f"{payload['frames_per_second']:.1f} frames/s)")
    if payload["contact_sheet"]:
        text += f"\ncontact sheet: {payload['contact_sheet']}"
    emit(args, payload, text)
    return 0


def render_stage(stage_path: str | os.PathLike[str], output: str | os.PathLike[str], *, frames: str | None = None,
                 size: tuple[int, int] = (1280, 720), camera: str | None = None, motion_blur: int = 1,
                 shutter: float = 0.5, contact_sheet: str | os.PathLike[str] | None = None,
                 sheet_frames: list[int] | None = None, overlays: str = "", trail_joints: str | None = None,
                 msaa: int = 1, grid: bool = True, progress: bool = False) -> dict[str, Any]:
    """Playblast a stage file: what ``modan render`` does, callable from other commands (``modan demo``).

    Args:
        stage_path: The stage.
        output: Output pattern (``#`` for the frame number; the extension picks the format).
        frames: ``"A:B"`` or ``"A"``; default: the stage's range.
        size: Width and height in pixels.
        camera: A camera prim path, or None for the default framing.
        motion_blur: Renders per frame (1: none).
        shutter: Shutter interval in frames.
        contact_sheet: Where to write a contact sheet, or None.
        sheet_frames: Frames on the sheet (default: up to 12 spread over the range).
        overlays: Comma list (see ``modan_usd_viewer.overlays.OVERLAY_NAMES``).
        trail_joints: Comma list of joints the trails follow.
        msaa: Multisample count.
        grid: Draw the ground grid.
        progress: Show a progress bar on stderr (when it is a terminal).

    Returns:
        The JSON summary ``modan render --json`` prints.

    Raises:
        InputError: For any bad input, before anything is written.
    """
    width, height = size
    if motion_blur < 1:
        raise InputError(f"--motion-blur {motion_blur} must be >= 1 (1 means no blur)")
    if msaa not in MSAA_SAMPLES:
        raise InputError(f"--msaa {msaa} must be one of {', '.join(map(str, MSAA_SAMPLES))} (1 means off)")
    if not 0.0 < shutter <= 1.0:
        raise InputError(f"--shutter {shutter:g} must be in (0, 1] frames (0.5: a 180-degree shutter, 1: 360)")
    pb = _viewer()
    from modan_usd.usd.render_io import read_camera, read_render_data
    from modan_usd.usd.stage_io import open_stage
    from modan_usd_viewer.images import image_kind
    from modan_usd_viewer.overlays import Overlays
    from modan_usd_viewer.renderer import Renderer, RenderStyle
    from modan_usd_viewer.scene import Scene

    shown = Overlays.parse(overlays, trail_joints=tuple(n.strip() for n in (trail_joints or "").split(",")
                                                        if n.strip()))
    output = Path(output)
    image_kind(output)
    check_writable(output, "-o")
    sheet = Path(contact_sheet) if contact_sheet else None
    if sheet is not None:
        image_kind(sheet)
        check_writable(sheet, "--contact-sheet")
    stage = open_stage(stage_path)
    data = read_render_data(stage)
    frame_list = parse_frames(frames, data.meta.start_time, data.meta.end_time)
    pb.check_pattern(output, len(frame_list))
    scene = Scene.from_render_data(data, overlays=shown)
    _check_overlays(scene, shown)
    times = np.unique(np.concatenate([pb.shutter_times(f, motion_blur, shutter) for f in frame_list]))
    camera_at, camera_name = _camera(camera, stage, scene, frame_list, times, width / height, read_camera)
    renderer = Renderer(width, height, samples=msaa, style=RenderStyle(grid=grid))
    bar = _progress(len(frame_list)) if progress else None
    try:
        result = pb.playblast(renderer, scene, camera_at, frame_list, output, blur_samples=motion_blur,
                              shutter=shutter, sheet_path=sheet, sheet_frames=sheet_frames, progress=bar)
    finally:
        if bar is not None:
            bar.close()
        renderer.release()
    fps = len(frame_list) / result.total_s if result.total_s > 0 else float("nan")
    return {"stage": str(stage_path), "frames": [frame_list[0], frame_list[-1]], "count": len(frame_list),
            "files": [str(p) for p in result.files], "contact_sheet": str(result.contact_sheet or "") or None,
            "size": [width, height], "camera": camera_name, "motion_blur_samples": motion_blur,
            "shutter": shutter if motion_blur > 1 else 0.0, "overlays": list(shown.names),
            "render_s": round(result.render_s, 4), "write_s": round(result.write_s, 4),
            "total_s": round(result.total_s, 4), "frames_per_second": round(fps, 2)}


def _parse_list(text: str | None, what: str) -> list[int] | None:
    if not text:
        return None
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{what} '{text}' must be comma-separated whole frame numbers") from None


def _check_overlays(scene: Any, overlays: Any) -> None:
    if overlays.com and not scene.has_masses():
        raise InputError("overlay 'com' needs MODAN link masses (ModanLinkAPI); this stage has none "
                         "(run 'modan rig' on it first)")
    if overlays.trail_joints and not overlays.trails:
        raise InputError("--trail-joints names the joints of the trails overlay; add --overlays trails")
    if overlays.trails and overlays.trail_joints:
        names = sorted({n for t in scene.tracks for n in t.names})
        unknown = [n for n in overlays.trail_joints if n not in names]
        if unknown:
            raise InputError(f"--trail-joints: joint '{unknown[0]}' does not exist; joints are: {', '.join(names)}")


def _camera(path: str | None, stage: Any, scene: Any, frames: list[int], times: np.ndarray,
            aspect: float, read_camera: Any) -> tuple[Any, str]:
    from modan_usd_viewer.camera import frame_bounds, usd_camera_at

    if path:
        data = read_camera(stage, path, times)
        return (lambda t: usd_camera_at(data, t)), path
    lo, hi = scene.bounds(np.array(frames, dtype=float))
    camera = frame_bounds(lo, hi, up_axis=scene.up_axis, aspect=aspect)
    return (lambda t: camera), "default framing"


def _progress(total: int) -> Any:
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="frame", file=sys.stderr, disable=None, leave=False)
