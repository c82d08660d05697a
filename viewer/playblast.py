"""Playblasts: render frames to image files, with motion blur and a contact sheet.

Motion blur (Potmesil and Chakravarty's accumulation of instants): each frame
averages ``samples`` renders at times spread evenly over a shutter interval
centred on the frame, ``[t - s/2, t + s/2]`` with ``s`` the shutter in frames
(0.5 is a 180-degree shutter), both ends included, so a point moving at ``v``
per frame leaves a streak ``v * s`` long. Poses between the motion's samples
come from the scene's interpolation (UsdSkel's rules).

Files are written atomically by a background thread while the next frame
renders; if anything fails, every file this run wrote is removed.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from modan_usd.errors import InputError
from modan_usd_viewer.camera import Camera, view_matrix, view_projection
from modan_usd_viewer.images import contact_sheet, image_kind, smpte_timecode, thumbnail, write_image
from modan_usd_viewer.renderer import Renderer
from modan_usd_viewer.scene import Scene

_HASHES = re.compile(r"#+")


class Progress(Protocol):
    """What a progress bar needs (``tqdm`` fits)."""

    def update(self, n: int = 1) -> object:
        """Advance by ``n`` frames."""


def shutter_times(time_code: float, samples: int, shutter: float) -> np.ndarray:
    """Sub-frame times of one frame: ``samples`` evenly over ``[t - s/2, t + s/2]`` (one time without blur)."""
    if samples <= 1 or shutter <= 0:
        return np.array([float(time_code)])
    return float(time_code) + shutter * (np.arange(samples) / (samples - 1) - 0.5)


def frame_path(pattern: str | Path, frame: int) -> Path:
    """The file of a frame: the last run of ``#`` in the name becomes the zero-padded frame number."""
    pattern = Path(pattern)
    runs = list(_HASHES.finditer(pattern.name))
    if not runs:
        return pattern
    run = runs[-1]
    name = pattern.name[:run.start()] + f"{int(frame):0{len(run.group())}d}" + pattern.name[run.end():]
    return pattern.with_name(name)


def check_pattern(pattern: str | Path, n_frames: int) -> str:
    """Validate an output pattern and return the colour it stores (``linear``/``srgb``).

    Raises:
        InputError: Unknown extension, or several frames without ``#`` in the name.
    """
    kind = image_kind(pattern)
    if n_frames > 1 and not _HASHES.search(Path(pattern).name):
        raise InputError(f"-o '{pattern}' needs '#' characters for the frame number (e.g. frame.####.exr) "
                         f"to write {n_frames} frames")
    return kind


@dataclass
class PlayblastResult:
    """What a playblast wrote and how long it took.

    Attributes:
        files: Frame files in frame order.
        frames: Frame numbers.
        contact_sheet: The contact sheet, when one was asked for.
        render_s: Wall time spent rendering and reading back, s.
        write_s: Time the writer thread spent writing files, s.
        total_s: Wall time of the whole playblast, s.
    """

    files: list[Path] = field(default_factory=list)
    frames: list[int] = field(default_factory=list)
    contact_sheet: Path | None = None
    render_s: float = 0.0
    write_s: float = 0.0
    total_s: float = 0.0


def frame_metadata(scene: Scene, camera: Camera, frame: int, times: np.ndarray, shutter: float,
                   aspect: float) -> dict[str, object]:
    """EXR/PNG attributes of a frame: frame, time code, camera, blur settings, matrices."""
    cam = camera.conformed(aspect)
    fps = float(scene.meta.time_codes_per_second)
    rate = (int(round(fps)), 1) if abs(fps - round(fps)) < 1e-9 else (int(round(fps * 1000)), 1000)
    return {
        "modan:frame": int(frame), "modan:timeCode": float(frame), "modan:camera": camera.name or "default framing",
        "modan:stage": str(scene.meta.identifier), "modan:motionBlurSamples": int(len(times)),
        "modan:shutter": float(shutter if len(times) > 1 else 0.0), "modan:upAxis": scene.up_axis,
        "FramesPerSecond": rate, "smpte:TimeCode": smpte_timecode(frame, fps),
        "worldToCamera": view_matrix(cam), "worldToNDC": view_projection(cam),
    }


def playblast(renderer: Renderer, scene: Scene, camera_at: Callable[[float], Camera], frames: Sequence[int],
              pattern: str | Path, *, blur_samples: int = 1, shutter: float = 0.5,
              sheet_path: str | Path | None = None, sheet_frames: Sequence[int] | None = None,
              sheet_width: int = 320, progress: Progress | None = None) -> PlayblastResult:
    """Render frames to files.

    Args:
        renderer: The renderer (its size is the image size).
        scene: What to draw.
        camera_at: The camera at a time code (sub-frame times included).
        frames: Frame numbers (time codes) to render.
        pattern: Output path with ``#`` for the frame number; the extension picks the format.
        blur_samples: Renders averaged per frame (1: no motion blur).
        shutter: Shutter interval in frames.
        sheet_path: Where to write a contact sheet, or None.
        sheet_frames: Frames on the sheet (default: up to 12 spread over ``frames``).
        sheet_width: Thumbnail width, px.
        progress: Advanced once per frame.

    Returns:
        The files written and timings.

    Raises:
        InputError: Bad pattern or sheet frames; ImageWriteError when a file cannot be written.
    """
    kind = check_pattern(pattern, len(frames))
    if sheet_path is not None:
        image_kind(sheet_path)
        sheet_frames = _sheet_frames(frames, sheet_frames)
    result = PlayblastResult()
    thumbs: list[tuple[str, np.ndarray]] = []
    pending: list[Future] = []
    start = time.perf_counter()
    written: list[Path] = []

    def write(path: Path, pixels: np.ndarray, meta: dict[str, object]) -> float:
        t0 = time.perf_counter()
        write_image(path, pixels, meta)
        written.append(path)
        return time.perf_counter() - t0

    try:
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="modan-write") as pool:
            for frame in frames:
                times = shutter_times(frame, blur_samples, shutter)
                cameras = [camera_at(float(t)) for t in times]
                t0 = time.perf_counter()
                renderer.render(scene, cameras if len(cameras) > 1 else cameras[0], times, srgb=kind == "srgb")
                pixels = renderer.read()
                result.render_s += time.perf_counter() - t0
                meta = frame_metadata(scene, camera_at(float(frame)), frame, times, shutter, renderer.aspect)
                path = frame_path(pattern, frame)
                result.files.append(path)
                result.frames.append(int(frame))
                pending.append(pool.submit(write, path, pixels, meta))
                if len(pending) > 2:
                    result.write_s += pending.pop(0).result()
                if sheet_frames is not None and frame in sheet_frames:
                    thumbs.append((f"{frame}", thumbnail(pixels, sheet_width, linear=kind == "linear")))
                if progress is not None:
                    progress.update(1)
            for f in pending:
                result.write_s += f.result()
        if sheet_path is not None:
            t0 = time.perf_counter()
            result.contact_sheet = write_image(sheet_path, contact_sheet(thumbs), {"modan:frames": ",".join(
                label for label, _ in thumbs)})
            written.append(Path(sheet_path))
            result.write_s += time.perf_counter() - t0
    except BaseException:
        for f in pending:
            f.cancel()
        for path in written:
            Path(path).unlink(missing_ok=True)
        raise
    result.total_s = time.perf_counter() - start
    return result


def _sheet_frames(frames: Sequence[int], chosen: Sequence[int] | None, limit: int = 12) -> set[int]:
    if chosen:
        missing = sorted(set(chosen) - set(frames))
        if missing:
            raise InputError(f"contact sheet frames {missing} are not among the rendered frames "
                             f"{frames[0]}..{frames[-1]}")
        return set(chosen)
    picks = np.linspace(0, len(frames) - 1, min(limit, len(frames))).round().astype(int)
    return {int(frames[i]) for i in picks}
