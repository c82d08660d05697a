"""Image files with OpenImageIO: atomic writes, frame metadata, thumbnails and contact sheets.

EXR frames hold linear colour as 16-bit float (``half``, ZIP compressed,
EXR's usual playblast format); PNG, JPEG and TIFF hold sRGB 8-bit (PNG with
light compression and no row filters, which writes 2-5x faster). Every file
is written to a hidden temporary file in its folder and renamed into place,
so a reader never sees half a frame. OpenImageIO wants (height, width,
channels) arrays.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import OpenImageIO as oiio  # noqa: N813  (the library's own short name)

from modan_usd.errors import InputError

IMAGE_EXTENSIONS: dict[str, str] = {".exr": "linear", ".png": "srgb", ".jpg": "srgb", ".jpeg": "srgb",
                                    ".tif": "srgb", ".tiff": "srgb"}
"""Supported extensions and the colour each stores."""


class ImageWriteError(InputError):
    """An image file could not be written."""


def image_kind(path: str | os.PathLike[str]) -> str:
    """``"linear"`` or ``"srgb"`` for a file name.

    Raises:
        InputError: For an unknown extension (the message lists the known ones).
    """
    ext = Path(path).suffix.lower()
    if ext not in IMAGE_EXTENSIONS:
        raise InputError(f"'{path}' has an unknown image extension '{ext or '(none)'}'; "
                         f"use one of {', '.join(IMAGE_EXTENSIONS)}")
    return IMAGE_EXTENSIONS[ext]


def smpte_timecode(time_code: float, fps: float) -> tuple[int, int]:
    """SMPTE time code (BCD-packed time word, user bits) of a time code at ``fps`` (no drop frame)."""
    rate = max(int(round(fps)), 1)
    total = max(int(round(time_code)), 0)
    frames, seconds = total % rate, total // rate
    hh, mm, ss = (seconds // 3600) % 24, (seconds // 60) % 60, seconds % 60

    def bcd(value: int) -> int:
        return ((value // 10) << 4) | (value % 10)

    return (bcd(hh) << 24) | (bcd(mm) << 16) | (bcd(ss) << 8) | bcd(min(frames, 99)), 0


def _set_attribute(spec: oiio.ImageSpec, name: str, value: object) -> None:
    if isinstance(value, np.ndarray) and value.shape == (4, 4):
        # OpenImageIO (Imath) matrices multiply row vectors: store the transpose
        spec.attribute(name, oiio.TypeMatrix, tuple(float(v) for v in value.T.reshape(-1)))
    elif isinstance(value, bool | np.bool_):
        spec.attribute(name, int(value))
    elif isinstance(value, int | np.integer):
        spec.attribute(name, int(value))
    elif isinstance(value, float | np.floating):
        spec.attribute(name, float(value))
    elif isinstance(value, tuple) and name == "smpte:TimeCode":
        spec.attribute(name, oiio.TypeTimeCode, value)
    elif isinstance(value, tuple) and name == "FramesPerSecond":
        spec.attribute(name, oiio.TypeRational, value)
    else:
        spec.attribute(name, str(value))


def write_image(path: str | os.PathLike[str], pixels: np.ndarray,
                metadata: Mapping[str, object] | None = None) -> Path:
    """Write an image atomically (temporary file in the same folder, then ``os.replace``).

    Args:
        path: Destination; the extension picks the format (see ``IMAGE_EXTENSIONS``).
        pixels: (height, width, channels) linear float (half or single) for EXR, uint8 sRGB otherwise.
        metadata: Extra attributes (ints, floats, strings, 4x4 matrices).

    Returns:
        The destination path.

    Raises:
        ImageWriteError: When the file cannot be written (nothing is left behind).
    """
    path = Path(path)
    kind = image_kind(path)
    pixels = np.ascontiguousarray(pixels)
    h, w = pixels.shape[:2]
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    spec = oiio.ImageSpec(w, h, channels, oiio.HALF if kind == "linear" else oiio.UINT8)
    if kind == "linear":
        spec.attribute("compression", "zip")
    elif path.suffix.lower() == ".png":  # no row filters, light deflate: 2-5x faster, files ~25 % larger
        spec.attribute("png:compressionLevel", 3)
        spec.attribute("png:filter", 8)
    spec.attribute("oiio:ColorSpace", "lin_rec709" if kind == "linear" else "srgb_rec709_scene")
    spec.attribute("Software", "MODAN for USD")
    for name, value in (metadata or {}).items():
        _set_attribute(spec, name, value)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise ImageWriteError(f"cannot write '{path}': {oiio.geterror().strip() or 'no image writer'}")
        ok = out.open(str(tmp), spec) and out.write_image(pixels)
        error = out.geterror().strip()
        ok = out.close() and ok
        if not ok or not tmp.exists():
            raise ImageWriteError(f"cannot write '{path}': {error or oiio.geterror().strip() or 'write failed'}")
        os.replace(tmp, path)
    except OSError as exc:
        raise ImageWriteError(f"cannot write '{path}': {exc.strerror or exc}") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_image(path: str | os.PathLike[str]) -> tuple[np.ndarray, dict[str, object]]:
    """Pixels as float32 (height, width, channels) and the file's attributes."""
    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise InputError(f"cannot read image '{path}': {buf.geterror().strip()}")
    spec = buf.spec()
    attrs = {a.name: a.value for a in spec.extra_attribs}
    return buf.get_pixels(oiio.FLOAT), attrs


def thumbnail(pixels: np.ndarray, width: int, *, linear: bool) -> np.ndarray:
    """A box-filtered downscale by a whole factor to about ``width`` pixels across, as sRGB uint8.

    Averaging happens in linear light (sRGB input is decoded first).
    """
    h, w = pixels.shape[:2]
    k = max(1, int(round(w / max(int(width), 1))))
    data = np.asarray(pixels[: h // k * k, : w // k * k, :3], dtype=np.float32)
    if not linear:
        data = data / 255.0
        data = np.where(data <= 0.04045, data / 12.92, ((data + 0.055) / 1.055) ** 2.4)
    data = data.reshape(h // k, k, w // k, k, 3).mean(axis=(1, 3))
    x = np.clip(data, 0.0, 1.0)
    encoded = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.clip(np.round(encoded * 255.0), 0, 255).astype(np.uint8)


def contact_sheet(thumbs: list[tuple[str, np.ndarray]], *, columns: int = 4, gap: int = 6,
                  background: tuple[int, int, int] = (24, 25, 28)) -> np.ndarray:
    """Lay labelled sRGB thumbnails out in a grid.

    Args:
        thumbs: ``(label, (h, w, 3) uint8)`` pairs, all the same size.
        columns: Thumbnails per row.
        gap: Pixels between thumbnails and around the sheet.
        background: Sheet colour (sRGB 8-bit).

    Returns:
        (H, W, 3) uint8 sheet.
    """
    if not thumbs:
        raise ValueError("a contact sheet needs at least one frame")
    th, tw = thumbs[0][1].shape[:2]
    columns = max(1, min(columns, len(thumbs)))
    rows = -(-len(thumbs) // columns)
    sheet = np.empty((rows * (th + gap) + gap, columns * (tw + gap) + gap, 3), dtype=np.uint8)
    sheet[:] = background
    for k, (_, image) in enumerate(thumbs):
        r, c = divmod(k, columns)
        y, x = gap + r * (th + gap), gap + c * (tw + gap)
        sheet[y:y + th, x:x + tw] = image[..., :3]
    buf = oiio.ImageBuf(sheet)
    size = max(10, th // 10)
    for k, (label, _) in enumerate(thumbs):
        r, c = divmod(k, columns)
        y, x = gap + r * (th + gap), gap + c * (tw + gap)
        oiio.ImageBufAlgo.render_text(buf, x + size // 2, y + th - size // 2, label, size, "DroidSans",
                                      (1.0, 1.0, 1.0), shadow=1)
    return buf.get_pixels(oiio.UINT8)
