"""Renderer benchmark: 1280x720 frames of the 54-DOF humanoid walking, with overlays.

``run(repeats)`` returns rows (name, median_s, min_s, max_s, n, fps, notes):

* ``render_exr`` / ``render_png``: one frame rendered and read back (linear
  float for EXR, sRGB 8-bit for PNG), overlays joints, com, pins, contacts,
  trails. The goal: at least 30 frames per second on Mesa's llvmpipe.
* ``render_exr_blur8``: the same with 8 motion-blur sub-frames.
* ``write_exr`` / ``write_png``: writing one such frame with OpenImageIO.
* ``playblast_exr`` / ``playblast_png`` / ``playblast_exr_blur8``: whole playblasts (rendering
  overlapped with a writer thread), per frame, with ``write_share``: the
  writer's busy time over the wall time.

Run with ``modan bench render`` (once registered) or ``python tests/benchmarks/bench_render.py``.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import modan_usd
from modan_usd.character.annotations import StoredPin
from modan_usd.usd.annotations_io import write_pins
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.motion_io import write_motion
from modan_usd.usd.render_io import read_render_data
from modan_usd.usd.stage_io import new_stage

WIDTH, HEIGHT = 1280, 720
OVERLAYS = "joints,com,pins,contacts,trails"
FRAMES = 48


def _walk(kin, times: np.ndarray) -> np.ndarray:
    Q = np.tile(kin.neutral(), (len(times), 1))
    c = kin.character
    phase = 2 * np.pi * times / 24.0
    Q[:, 2] = 0.02 * times
    for name, sign in (("LeftArm", -1.0), ("RightArm", 1.0)):
        i = kin.idx_q[c.index(name)]
        Q[:, i:i + 4] = Rotation.from_euler("zx", np.stack([np.full_like(phase, 1.2 * sign),
                                                           0.5 * sign * np.sin(phase)], 1)).as_quat()
    for name, sign in (("LeftUpLeg", -1.0), ("RightUpLeg", 1.0)):
        i = kin.idx_q[c.index(name)]
        Q[:, i:i + 4] = Rotation.from_euler("x", (0.45 * sign * np.sin(phase))[:, None]).as_quat()
    return Q


def build_scene():
    """The 54-DOF humanoid walking for FRAMES frames, with a pin and a contact, as a viewer scene."""
    from modan_usd_viewer.overlays import Overlays
    from modan_usd_viewer.scene import Scene

    character = modan_usd.build_humanoid(54, 1.75, 70.0)
    stage = new_stage(time_codes_per_second=24.0)
    root = write_character(stage, character)
    kin = modan_usd.build_model(character)
    times = np.arange(FRAMES, dtype=float)
    write_motion(stage, kin, times, _walk(kin, times), "/Humanoid/Animations/Walk")
    write_pins(stage, root, character, [
        StoredPin(name="HandPin", link="LeftHand", point_m=np.zeros(3), p_world_target_m=np.array([0.4, 1.1, 0.3])),
        StoredPin(name="FootContact", link="RightFoot", kind="contact"),
    ])
    return Scene.from_render_data(read_render_data(stage), overlays=Overlays.parse(OVERLAYS))


def _row(name: str, samples: list[float], **notes: object) -> dict:
    median = statistics.median(samples)
    return {"name": name, "median_s": median, "min_s": min(samples), "max_s": max(samples), "n": len(samples),
            "fps": round(1.0 / median, 1) if median > 0 else float("inf"), **notes}


def _timed(fn, repeats: int) -> list[float]:
    out = []
    for k in range(repeats):
        t0 = time.perf_counter()
        fn(k)
        out.append(time.perf_counter() - t0)
    return out


def run(repeats: int = 20) -> list[dict]:
    """Time the renderer; see the module docstring for the rows."""
    from modan_usd_viewer import playblast as pb
    from modan_usd_viewer.camera import frame_bounds
    from modan_usd_viewer.images import write_image
    from modan_usd_viewer.renderer import Renderer

    scene = build_scene()
    renderer = Renderer(WIDTH, HEIGHT)
    lo, hi = scene.bounds(np.arange(FRAMES, dtype=float))
    camera = frame_bounds(lo, hi, up_axis=scene.up_axis, aspect=renderer.aspect)
    frame = lambda k: float(k % FRAMES)  # noqa: E731
    for t in range(FRAMES):  # warm the pose cache and the GL pipeline, as a playblast's second pass would be
        renderer.render(scene, camera, float(t))
    renderer.read()
    rows = []
    last: dict[str, np.ndarray] = {}

    def render(k: int, *, srgb: bool = False, blur: int = 1) -> None:
        renderer.render(scene, camera, pb.shutter_times(frame(k), blur, 0.5), srgb=srgb)
        last["srgb" if srgb else "linear"] = renderer.read()

    rows.append(_row("render_exr", _timed(render, repeats), overlays=OVERLAYS, size=f"{WIDTH}x{HEIGHT}"))
    rows.append(_row("render_png", _timed(lambda k: render(k, srgb=True), repeats), overlays=OVERLAYS))
    rows.append(_row("render_exr_blur8", _timed(lambda k: render(k, blur=8), max(3, repeats // 4)),
                     motion_blur_samples=8))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, key in (("write_exr", "linear"), ("write_png", "srgb")):
            ext = "exr" if key == "linear" else "png"
            rows.append(_row(name, _timed(lambda k, key=key, ext=ext: write_image(folder / f"w{k}.{ext}", last[key]),
                                          max(3, repeats // 2))))
        for name, blur, ext in (("playblast_exr", 1, "exr"), ("playblast_png", 1, "png"),
                                ("playblast_exr_blur8", 8, "exr")):
            n = max(4, repeats if blur == 1 else repeats // 4)
            result = pb.playblast(renderer, scene, lambda t: camera, list(range(n)), folder / f"{name}.####.{ext}",
                                  blur_samples=blur, shutter=0.5)
            per_frame = result.total_s / n
            rows.append({**_row(name, [per_frame]), "n": n,
                         "write_share": round(result.write_s / result.total_s, 3),
                         "render_share": round(result.render_s / result.total_s, 3)})
    render_s, write_s = rows[0]["median_s"], rows[3]["median_s"]
    rows[3]["share_if_serial"] = round(write_s / (render_s + write_s), 3)
    renderer.release()
    return rows


if __name__ == "__main__":
    for row in run(int(sys.argv[1]) if len(sys.argv) > 1 else 20):
        print(row)
