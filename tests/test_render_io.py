"""What the renderer draws, judged by UsdSkel: skinning, interpolation, units, props and cameras (no GL)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_file
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt
from test_render_support import humanoid_stage

from modan_usd.errors import InputError, StageError
from modan_usd.usd.render_io import (
    list_cameras,
    read_camera,
    read_render_data,
    triangulate,
    usdskel_skinned_points,
)
from modan_usd.usd.stage_io import new_stage, open_stage

pytest.importorskip("modan_usd_viewer.scene")
from modan_usd_viewer.scene import Scene  # noqa: E402

REL_TOL = 1e-5  # of the character's height, as the issue requires


def _height(points: np.ndarray) -> float:
    return float(np.ptp(points, axis=0).max())


def _check_skinning(stage: Usd.Stage, times) -> float:
    """Largest |ours - UsdSkel| over meshes and times, relative to the character's height."""
    scene = Scene.from_render_data(read_render_data(stage))
    assert any(b.skeleton >= 0 for b in scene.batches), "nothing skinned to check"
    worst = 0.0
    for batch in scene.batches:
        if batch.skeleton < 0:
            continue
        for t in times:
            ours = scene.world_points(batch, t)
            ref = np.concatenate([usdskel_skinned_points(stage, p, t) for p in batch.paths])
            worst = max(worst, float(np.abs(ours - ref).max()) / _height(ref))
    return worst


@pytest.mark.parametrize("asset", ["CesiumMan.usdz", "RiggedFigure.usdz"])
def test_skinning_equals_usdskel_on_real_assets(asset):
    stage = open_stage(shared_file(f"usdskel/{asset}"))
    samples = read_render_data(stage).skeletons[0].times
    between = 0.5 * (samples[:-1] + samples[1:])  # UsdSkel interpolates there; so must we
    thirds = samples[:-1] + (samples[1:] - samples[:-1]) / 3.0
    assert _check_skinning(stage, np.concatenate([samples, between[:12], thirds[:6]])) < REL_TOL


def test_cesium_man_sits_under_a_z_up_prim_and_stands_up_in_y():
    stage = open_stage(shared_file("usdskel/CesiumMan.usdz"))
    data = read_render_data(stage)
    assert data.meta.up_axis == "Y" and data.meta.time_codes_per_second == 24.0
    assert not np.allclose(data.skeletons[0].M_world_skel, np.eye(4))  # the Z_UP and Armature transforms
    scene = Scene.from_render_data(data)
    lo, hi = scene.bounds(data.skeletons[0].times)
    extent = hi - lo
    assert extent[1] == extent.max() and 1.0 < extent[1] < 2.0  # upright along +Y, a human size in metres


def test_rigid_segment_meshes_skin_like_usdskel():
    stage, _ = humanoid_stage(54, frames=6)
    assert _check_skinning(stage, [0.0, 2.0, 2.5, 4.25, 5.0]) < REL_TOL


def test_poses_between_samples_equal_usdskel_skinning_transforms():
    stage = open_stage(shared_file("usdskel/RiggedFigure.usdz"))  # only two keys: t=0 and t=30
    scene = Scene.from_render_data(read_render_data(stage))
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath(scene.tracks[0].poses.path))
    query = UsdSkel.Cache().GetSkelQuery(skeleton)
    for t in (0.0, 7.5, 15.0, 29.0, 30.0, 45.0):
        ref = np.swapaxes(np.array(query.ComputeSkinningTransforms(Usd.TimeCode(t))), -1, -2)
        assert np.abs(scene.pose_at(t)[0].palette - ref).max() < 1e-5, t


def test_stage_units_are_folded_into_metres(tmp_path):
    character_stage, _ = humanoid_stage(40, frames=2)
    layer = tmp_path / "humanoid.usda"
    character_stage.GetRootLayer().Export(str(layer))
    stage = new_stage(up_axis="Y", meters_per_unit=0.01)  # centimetres
    holder = UsdGeom.Xform.Define(stage, "/Shot/Holder")
    holder.AddScaleOp().Set(Gf.Vec3f(100.0, 100.0, 100.0))
    stage.DefinePrim("/Shot/Holder/Humanoid").GetReferences().AddReference(str(layer), "/Humanoid")
    scene = Scene.from_render_data(read_render_data(stage))
    assert [b.skeleton for b in scene.batches] == [0]
    lo, hi = scene.bounds(np.array([0.0]))
    assert 1.6 < hi[1] - lo[1] < 1.8  # 175 cm reads as 1.75 m
    assert _check_skinning(stage, [0.0, 1.0]) < REL_TOL


def test_triangulate_quads_pentagons_holes_and_left_handed():
    tris = triangulate(np.array([4, 5, 3]), np.arange(12), np.array([2]))
    assert tris.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8]]
    assert triangulate(np.array([3]), np.array([0, 1, 2]), left_handed=True).tolist() == [[2, 1, 0]]


def _static_cube(stage: Usd.Stage, path: str, offset) -> None:
    cube = UsdGeom.Mesh.Define(stage, path)
    pts = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float32)
    cube.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    cube.CreateFaceVertexCountsAttr([4] * 6)
    cube.CreateFaceVertexIndicesAttr([0, 1, 3, 2, 4, 6, 7, 5, 0, 4, 5, 1, 2, 3, 7, 6, 0, 2, 6, 4, 1, 5, 7, 3])
    cube.AddTranslateOp().Set(Gf.Vec3d(*offset))


def test_unbound_meshes_are_static_props_in_world_space():
    stage, _ = humanoid_stage(40, frames=2)
    _static_cube(stage, "/Set/Box", (2.0, 0.0, 0.0))
    guide = UsdGeom.Mesh.Define(stage, "/Set/Guide")
    guide.CreatePurposeAttr(UsdGeom.Tokens.guide)
    data = read_render_data(stage)
    props = [m for m in data.meshes if m.skeleton < 0]
    assert [m.path for m in props] == ["/Set/Box"]
    scene = Scene.from_render_data(data)
    box = scene.world_points(scene.batches[-1], 0.0)
    assert np.allclose(box.min(0), [2, 0, 0]) and np.allclose(box.max(0), [3, 1, 1])


def test_joint_order_of_a_mesh_is_mapped_to_the_skeleton():
    stage = new_stage()
    root = UsdSkel.Root.Define(stage, "/Rig")
    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    skel.CreateJointsAttr(["A", "A/B"])
    rest = [Gf.Matrix4d(1.0), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0, 1, 0))]
    skel.CreateRestTransformsAttr(rest)
    skel.CreateBindTransformsAttr([Gf.Matrix4d(1.0), Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0, 1, 0))])
    anim = UsdSkel.Animation.Define(stage, "/Rig/Anim")
    anim.CreateJointsAttr(["A", "A/B"])
    anim.CreateTranslationsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0), Gf.Vec3f(0, 1, 0)]), 0.0)
    anim.CreateRotationsAttr().Set(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0), Gf.Quatf(0.7071068, 0, 0, 0.7071068)]), 0.0)
    anim.CreateScalesAttr().Set(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * 2), 0.0)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    _static_cube(stage, "/Rig/Mesh", (0.0, 0.0, 0.0))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Rig/Mesh"))
    mesh.GetPrim().GetAttribute("xformOp:translate").Set(Gf.Vec3d(0, 1, 0))  # ignored by skinning
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointsAttr(["A/B", "A"])  # the mesh's own order
    binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray([0, 1] * 8))
    binding.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray([0.75, 0.25] * 8))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(0, 1.5, 0)))
    assert root
    assert _check_skinning(stage, [0.0]) < REL_TOL
    assert read_render_data(stage).meshes[0].joint_indices[0].tolist() == [1, 0]


def test_a_stage_with_nothing_to_draw_is_refused():
    stage = new_stage()
    UsdGeom.Xform.Define(stage, "/Empty")
    with pytest.raises(StageError, match="nothing to draw"):
        read_render_data(stage)


def test_cameras_are_listed_and_sampled_in_metres():
    stage = new_stage(meters_per_unit=0.01)
    cam = UsdGeom.Camera.Define(stage, "/Cams/Main")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 150, 500))
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(10, 10000))
    assert list_cameras(stage) == ("/Cams/Main",)
    data = read_camera(stage, "/Cams/Main", np.array([0.0, 1.0]))
    assert np.allclose(data.T_world_cam[0, :3, 3], [0, 1.5, 5.0])
    assert np.allclose(data.clipping_m[0], [0.1, 100.0])
    assert np.allclose(data.window[0, 1] - data.window[0, 0], cam.GetHorizontalApertureAttr().Get() / 35.0)
    with pytest.raises(InputError, match=r"camera '/Nope' does not exist; cameras are: /Cams/Main"):
        read_camera(stage, "/Nope", np.array([0.0]))
    assert Sdf.Path("/Cams/Main") == cam.GetPath()
