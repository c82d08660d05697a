"""The moderngl renderer on EGL: GPU skinning, golden images, CesiumMan's silhouette, motion blur, files.

Golden images (``tests/golden/*.png``) are compared with OpenImageIO's
``ImageBufAlgo.compare``: a pixel fails when any channel differs by more than
``FAIL_THRESHOLD`` (10 % of full scale); an image passes when at most
``MAX_FAIL_FRACTION`` (0.5 %) of its pixels fail and the mean error stays
below ``MAX_MEAN_ERROR``. That absorbs edge rasterization differences between
Mesa versions and catches a limb that moved. Regenerate with
``MODAN_UPDATE_GOLDEN=1 pytest tests/test_render_gl.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_file
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt
from test_render_support import humanoid_stage

from modan_usd.usd.render_io import read_camera, read_render_data, usdskel_skinned_points
from modan_usd.usd.stage_io import new_stage, open_stage

oiio = pytest.importorskip("OpenImageIO")
pytest.importorskip("moderngl")
from modan_usd_viewer import playblast as pb  # noqa: E402
from modan_usd_viewer.camera import (  # noqa: E402
    frame_bounds,
    look_at,
    orthographic_camera,
    project,
    usd_camera_at,
)
from modan_usd_viewer.images import ImageWriteError, read_image, write_image  # noqa: E402
from modan_usd_viewer.overlays import Overlays  # noqa: E402
from modan_usd_viewer.renderer import Renderer, RendererUnavailableError, RenderStyle  # noqa: E402
from modan_usd_viewer.scene import Scene  # noqa: E402

GOLDEN = Path(__file__).resolve().parent / "golden"
FAIL_THRESHOLD = 0.1
MAX_FAIL_FRACTION = 0.005
MAX_MEAN_ERROR = 0.005
BLACK = RenderStyle(background=(0.0, 0.0, 0.0), grid=False)


@pytest.fixture(scope="module")
def renderer():
    try:
        r = Renderer(320, 240)
    except RendererUnavailableError as exc:
        pytest.skip(str(exc))
    yield r
    r.release()


@pytest.fixture(scope="module")
def black(renderer):
    r = Renderer(320, 240, ctx=renderer.ctx, style=BLACK)
    yield r
    r.release()


def _compare(pixels: np.ndarray, path: Path):
    ours = oiio.ImageBuf(np.ascontiguousarray(pixels))
    result = oiio.ImageBufAlgo.compare(ours, oiio.ImageBuf(str(path)), FAIL_THRESHOLD, FAIL_THRESHOLD / 2)
    return result, result.nfail / (pixels.shape[0] * pixels.shape[1])


def assert_matches_golden(name: str, pixels: np.ndarray, tmp_path: Path) -> None:
    path = GOLDEN / name
    if os.environ.get("MODAN_UPDATE_GOLDEN"):
        GOLDEN.mkdir(exist_ok=True)
        write_image(path, pixels)
    assert path.exists(), f"golden image {path} is missing; run with MODAN_UPDATE_GOLDEN=1"
    result, fraction = _compare(pixels, path)
    if fraction > MAX_FAIL_FRACTION or result.meanerror > MAX_MEAN_ERROR:
        write_image(tmp_path / name, pixels)
        pytest.fail(f"{name}: {fraction:.2%} of pixels differ by more than {FAIL_THRESHOLD} "
                    f"(mean error {result.meanerror:.4f}); this render: {tmp_path / name}")


def _framed(scene: Scene, times, aspect: float):
    lo, hi = scene.bounds(np.asarray(times, dtype=float))
    return frame_bounds(lo, hi, up_axis=scene.up_axis, aspect=aspect)


def _mask(image: np.ndarray) -> np.ndarray:
    return image[..., :3].max(axis=2) > 0.004


def _bbox(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), xs.max() + 1, ys.min(), ys.max() + 1], dtype=float)


# --- skinning on the GPU --------------------------------------------------------------------------------------


@pytest.mark.parametrize("asset", ["CesiumMan.usdz", "RiggedFigure.usdz", None])
def test_gpu_skinning_equals_usdskel(renderer, asset):
    stage = open_stage(shared_file(f"usdskel/{asset}")) if asset else humanoid_stage(54, frames=4)[0]
    scene = Scene.from_render_data(read_render_data(stage))
    for t in scene.tracks[0].poses.times[[0, -1]].tolist() + [float(scene.tracks[0].poses.times[:2].mean())]:
        gpu = renderer.skin_on_gpu(scene, t)
        for batch, points in zip(scene.batches, gpu, strict=True):
            ref = np.concatenate([usdskel_skinned_points(stage, p, t) for p in batch.paths])
            assert np.abs(points - ref).max() < 1e-5 * np.ptp(ref, axis=0).max(), (asset, t)


# --- golden images --------------------------------------------------------------------------------------------


def test_golden_humanoid_rest(renderer, tmp_path):
    stage, _ = humanoid_stage(54, motion=False)
    scene = Scene.from_render_data(read_render_data(stage))
    image = renderer.image(scene, _framed(scene, [0.0], renderer.aspect), 0.0, srgb=True)
    assert_matches_golden("humanoid54_rest.png", image, tmp_path)


def test_golden_humanoid_walk_with_overlays(renderer, tmp_path):
    stage, _ = humanoid_stage(54, pins=True)
    scene = Scene.from_render_data(read_render_data(stage),
                                   overlays=Overlays.parse("joints,com,pins,contacts,trails,ghosts"))
    camera = _framed(scene, np.arange(24.0), renderer.aspect)
    image = renderer.image(scene, camera, 12.0, srgb=True)
    assert_matches_golden("humanoid54_walk_overlays.png", image, tmp_path)
    other = renderer.image(scene, camera, 15.0, srgb=True)  # the tolerance still sees three frames of walking
    _, fraction = _compare(other, GOLDEN / "humanoid54_walk_overlays.png")
    assert fraction > 4 * MAX_FAIL_FRACTION


def test_golden_cesium_man(renderer, tmp_path):
    stage = open_stage(shared_file("usdskel/CesiumMan.usdz"))
    scene = Scene.from_render_data(read_render_data(stage), overlays=Overlays.parse("joints"))
    image = renderer.image(scene, _framed(scene, np.arange(1.0, 49.0), renderer.aspect), 10.0, srgb=True)
    assert_matches_golden("cesiumman_frame10.png", image, tmp_path)


def test_rendering_is_deterministic(renderer):
    stage, _ = humanoid_stage(40, frames=4)
    scene = Scene.from_render_data(read_render_data(stage), overlays=Overlays.parse("joints"))
    camera = _framed(scene, [0.0, 3.0], renderer.aspect)
    a = renderer.image(scene, camera, 2.0).copy()
    assert np.array_equal(a, renderer.image(scene, camera, 2.0))


# --- the silhouette follows the animation ----------------------------------------------------------------------


def test_cesium_man_silhouette_moves_with_the_animation(black):
    stage = open_stage(shared_file("usdskel/CesiumMan.usdz"))
    scene = Scene.from_render_data(read_render_data(stage))
    camera = _framed(scene, np.arange(1.0, 49.0), black.aspect)
    masks = {}
    for t in (1.0, 7.0, 13.0, 19.0, 25.0):
        masks[t] = _mask(black.image(scene, camera, t))
        points = np.concatenate([scene.world_points(b, t) for b in scene.batches])
        px = project(camera.conformed(black.aspect), points, *black.size)
        expected = np.array([px[:, 0].min(), px[:, 0].max(), px[:, 1].min(), px[:, 1].max()])
        assert np.abs(_bbox(masks[t]) - expected).max() < 2.0, t  # the image is where the skinned mesh is
    frames = sorted(masks)
    for a, b in zip(frames[:-1], frames[1:], strict=True):
        iou = (masks[a] & masks[b]).sum() / (masks[a] | masks[b]).sum()
        assert iou < 0.85, (a, b, iou)  # the legs and arms moved


# --- motion blur ------------------------------------------------------------------------------------------------


SPEED_M_PER_FRAME = 0.3
HAND_M = 0.1


def _hand_stage() -> Usd.Stage:
    """A two-joint rig whose 'Hand' cube slides along +X, keyed only at whole frames."""
    stage = new_stage(time_codes_per_second=24.0)
    UsdSkel.Root.Define(stage, "/Rig")
    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    skel.CreateJointsAttr(["Body", "Body/Hand"])
    skel.CreateRestTransformsAttr([Gf.Matrix4d(1.0), Gf.Matrix4d(1.0)])
    skel.CreateBindTransformsAttr([Gf.Matrix4d(1.0), Gf.Matrix4d(1.0)])
    anim = UsdSkel.Animation.Define(stage, "/Rig/Anim")
    anim.CreateJointsAttr(["Body", "Body/Hand"])
    t_attr, r_attr = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr()
    for f in range(4):
        t_attr.Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(SPEED_M_PER_FRAME * f, 0, 0)]), float(f))
        r_attr.Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0)] * 2), float(f))
    anim.CreateScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 2))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Rig/Hand")
    h = HAND_M / 2
    pts = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)], dtype=np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    mesh.CreateFaceVertexCountsAttr([4] * 6)
    mesh.CreateFaceVertexIndicesAttr([0, 1, 3, 2, 4, 6, 7, 5, 0, 4, 5, 1, 2, 3, 7, 6, 0, 2, 6, 4, 1, 5, 7, 3])
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([1]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(3)
    return stage


@pytest.mark.parametrize("shutter", [0.25, 0.5, 1.0])
def test_motion_blur_streak_is_the_distance_travelled_during_the_shutter(black, shutter):
    scene = Scene.from_render_data(read_render_data(_hand_stage()))
    height_m = 1.0
    camera = orthographic_camera(np.array([0.45, 0.0, 0.0]), np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]),
                                 height_m, black.aspect)
    px_per_m = black.size[1] / height_m
    row = black.size[1] // 2

    def extent(image: np.ndarray) -> tuple[float, np.ndarray]:
        covered = image[row, :, :3].max(axis=1) > 0.002
        xs = np.flatnonzero(covered)
        return (xs.max() + 1 - xs.min()) / px_per_m, covered[xs.min():xs.max() + 1]

    sharp, _ = extent(black.image(scene, camera, 1.5))
    times = pb.shutter_times(1.5, 16, shutter)  # sub-frames between the keys at 1 and 2 are interpolated
    blurred, covered = extent(black.image(scene, camera, times))
    assert abs(sharp - HAND_M) < 2 / px_per_m
    assert abs((blurred - sharp) - SPEED_M_PER_FRAME * shutter) < 2.5 / px_per_m
    assert covered.all()  # one continuous streak, no gaps between sub-frames


def test_motion_blur_of_a_still_frame_changes_nothing(black):
    stage, _ = humanoid_stage(40, motion=False)
    scene = Scene.from_render_data(read_render_data(stage))
    camera = _framed(scene, [0.0], black.aspect)
    sharp = black.image(scene, camera, 0.0).copy()
    assert np.abs(black.image(scene, camera, pb.shutter_times(0.0, 4, 0.5)) - sharp).max() < 1e-5


# --- up axis and USD cameras ----------------------------------------------------------------------------------


def test_z_up_stage_renders_upright(black, tmp_path):
    humanoid, _ = humanoid_stage(40, frames=2)
    layer = tmp_path / "h.usda"
    humanoid.GetRootLayer().Export(str(layer))
    stage = new_stage(up_axis="Z")
    holder = UsdGeom.Xform.Define(stage, "/Holder")
    holder.AddRotateXOp().Set(90.0)  # Y-up asset turned to Z up
    stage.DefinePrim("/Holder/Humanoid").GetReferences().AddReference(str(layer), "/Humanoid")
    scene = Scene.from_render_data(read_render_data(stage))
    assert scene.up_axis == "Z" and [b.skeleton for b in scene.batches] == [0]
    x0, x1, y0, y1 = _bbox(_mask(black.image(scene, _framed(scene, [1.0], black.aspect), 1.0)))
    assert y1 - y0 > 1.4 * (x1 - x0)  # arms down: taller than wide, standing up in the image


def test_usd_camera_prim_is_used(black):
    stage, _ = humanoid_stage(40, frames=2)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    T = look_at([2.5, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0])
    cam.AddTransformOp().Set(Gf.Matrix4d(T.T.tolist()))
    cam.CreateFocalLengthAttr(35.0)
    camera = usd_camera_at(read_camera(stage, "/Cam", np.array([0.0])), 0.0)
    scene = Scene.from_render_data(read_render_data(stage))
    mask = _mask(black.image(scene, camera, 0.0))
    points = np.concatenate([scene.world_points(b, 0.0) for b in scene.batches])
    px = project(camera.conformed(black.aspect), points, *black.size)
    visible = px[(px[:, 0] > 0) & (px[:, 0] < 320) & (px[:, 1] > 0) & (px[:, 1] < 240)]
    x0, x1, y0, y1 = _bbox(mask)
    assert abs(x0 - visible[:, 0].min()) < 2 and abs(x1 - visible[:, 0].max()) < 2


# --- playblast files --------------------------------------------------------------------------------------------


def test_playblast_writes_exr_with_metadata_and_a_contact_sheet(renderer, tmp_path):
    stage, _ = humanoid_stage(40, frames=6)
    scene = Scene.from_render_data(read_render_data(stage))
    camera = _framed(scene, np.arange(6.0), renderer.aspect)
    result = pb.playblast(renderer, scene, lambda t: camera, [1, 2, 3], tmp_path / "f.####.exr", blur_samples=3,
                          shutter=0.5, sheet_path=tmp_path / "sheet.png")
    assert [p.name for p in result.files] == ["f.0001.exr", "f.0002.exr", "f.0003.exr"]
    pixels, attrs = read_image(result.files[1])
    assert pixels.shape == (240, 320, 3) and pixels.dtype == np.float32
    assert attrs["modan:frame"] == 2 and attrs["modan:timeCode"] == 2.0
    assert attrs["modan:camera"] == "default framing" and attrs["modan:motionBlurSamples"] == 3
    assert attrs["FramesPerSecond"] == (24, 1) and len(attrs["worldToCamera"]) == 16
    sheet, _ = read_image(result.contact_sheet)
    assert sheet.shape[1] > 3 * 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.0001.exr", "f.0002.exr", "f.0003.exr", "sheet.png"]


def test_a_failed_write_leaves_no_files(renderer, tmp_path, monkeypatch):
    stage, _ = humanoid_stage(40, frames=6)
    scene = Scene.from_render_data(read_render_data(stage))
    camera = _framed(scene, np.arange(6.0), renderer.aspect)
    calls = []

    def failing(path, pixels, metadata=None):
        calls.append(path)
        if len(calls) == 4:
            raise ImageWriteError(f"cannot write '{path}': disk full")
        return write_image(path, pixels, metadata)

    monkeypatch.setattr(pb, "write_image", failing)
    with pytest.raises(ImageWriteError, match="disk full"):
        pb.playblast(renderer, scene, lambda t: camera, list(range(6)), tmp_path / "f.####.png")
    assert list(tmp_path.iterdir()) == []


def test_frame_paths_and_shutter_times():
    assert pb.frame_path("out/f.####.exr", 7) == Path("out/f.0007.exr")
    assert pb.frame_path("f_##.png", 123) == Path("f_123.png")
    assert np.allclose(pb.shutter_times(10, 5, 0.5), [9.75, 9.875, 10.0, 10.125, 10.25])
    assert pb.shutter_times(3, 1, 0.5).tolist() == [3.0]
    with pytest.raises(Exception, match="needs '#'"):
        pb.check_pattern("f.exr", 2)
    with pytest.raises(Exception, match="unknown image extension"):
        pb.check_pattern("f.####.bmpx", 2)
