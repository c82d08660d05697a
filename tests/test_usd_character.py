"""Characters on stages: UsdSkel is the judge of the Pinocchio kinematics; round trips lose nothing."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt
from usd_helpers import max_errors, usdskel_world_m

from modan_usd import build_humanoid, build_model, link_placements
from modan_usd.usd.character_reader import read_character
from modan_usd.usd.character_writer import write_character
from modan_usd.usd.motion_io import read_motion, write_motion
from modan_usd.usd.stage_io import new_stage, open_stage, save_stage_as

TOL_M, TOL_RAD = 1e-6, 1e-6


def _written(tmp_path, dof=54, **kw):
    character = build_humanoid(dof, **kw)
    stage = new_stage()
    write_character(stage, character)
    path = save_stage_as(stage, tmp_path / f"h{dof}.usda")
    return character, open_stage(path)


def _random_q(kin, rng, n):
    lo, hi = -np.ones(kin.nq), np.ones(kin.nq)
    Q = []
    for _ in range(n):
        np.random.seed(int(rng.integers(1 << 31)))
        pin.seed(int(rng.integers(1 << 31)))
        Q.append(pin.randomConfiguration(kin.model, lo, hi))
    return np.array(Q)


@pytest.mark.parametrize("dof", [40, 48, 54])
def test_fk_equals_usdskel_at_rest(tmp_path, dof):
    _, stage = _written(tmp_path, dof)
    kin = build_model(read_character(stage))
    dt, dr = max_errors(link_placements(kin, kin.neutral()), usdskel_world_m(stage))
    assert dt < TOL_M and dr < TOL_RAD


@pytest.mark.parametrize("dof", [40, 54])
def test_fk_equals_usdskel_for_random_poses(tmp_path, dof):
    character, stage = _written(tmp_path, dof)
    kin = build_model(character)
    Q = _random_q(kin, np.random.default_rng(dof), 12)
    Q[:, :3] *= 3.0  # root up to 3 m away
    write_motion(stage, kin, np.arange(len(Q), dtype=float), Q, "/Humanoid/Animations/Random")
    path = save_stage_as(stage, tmp_path / "anim.usdc")
    stage = open_stage(path)
    kin2 = build_model(read_character(stage))
    for f, q in enumerate(Q):
        # float32 time samples: 1e-6 of the character's size
        dt, dr = max_errors(link_placements(kin2, q), usdskel_world_m(stage, float(f)))
        assert dt < 1e-6 * 3.0 + 2e-6 and dr < 2e-6


def test_round_trip_loses_nothing(tmp_path):
    character, stage = _written(tmp_path, 54, height_m=1.62, mass_kg=58.0)
    back = read_character(stage)
    assert back.link_names == character.link_names and back.preset == character.preset
    assert back.environment.__dict__ == pytest.approx(character.environment.__dict__, rel=1e-6)
    for a, b in zip(character.links, back.links, strict=True):
        assert (a.joint_type, a.parent, a.joint_path, a.role) == (b.joint_type, b.parent, b.joint_path, b.role)
        for field in ("T_parent_joint", "axis", "com_m", "inertia_kgm2", "limit_low_rad", "limit_high_rad"):
            assert np.allclose(getattr(a, field), getattr(b, field), atol=1e-6, rtol=1e-6), (a.name, field)
        for field in ("mass_kg", "stiffness_weight", "importance", "max_torque_nm"):
            assert getattr(a, field) == pytest.approx(getattr(b, field), rel=1e-6), (a.name, field)
    # and stage -> description -> stage -> description is a fixed point
    stage2 = new_stage()
    write_character(stage2, back)
    again = read_character(open_stage(save_stage_as(stage2, tmp_path / "again.usda")))
    for a, b in zip(back.links, again.links, strict=True):
        assert np.allclose(a.inertia_kgm2, b.inertia_kgm2, atol=1e-7) and a.mass_kg == pytest.approx(b.mass_kg)


def test_every_value_is_authored(tmp_path):
    _, stage = _written(tmp_path, 48)
    prim = stage.GetPrimAtPath("/Humanoid/Links/LeftLeg")
    modan = [a for a in prim.GetAttributes() if a.GetName().startswith("modan:")]
    assert len(modan) >= 13 and all(a.HasAuthoredValue() for a in modan)
    assert prim.GetAttribute("modan:limit:angle:high").Get() == pytest.approx(135.0)
    root = stage.GetPrimAtPath("/Humanoid")
    assert all(a.HasAuthoredValue() for a in root.GetAttributes() if a.GetName().startswith("modan:"))
    layer = stage.GetRootLayer()
    for key in ("upAxis", "metersPerUnit", "kilogramsPerUnit", "timeCodesPerSecond"):
        assert layer.pseudoRoot.HasInfo(key), key


def test_meshes_are_rigidly_bound_and_skinned_by_usdskel(tmp_path):
    character, stage = _written(tmp_path, 40)
    kin = build_model(character)
    q = _random_q(kin, np.random.default_rng(0), 1)[0]
    write_motion(stage, kin, np.array([0.0]), q[None], "/Humanoid/Animations/Pose")
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Humanoid"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    bindings = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    targets = bindings[0].GetSkinningTargets()
    assert len(targets) == len(character.links)
    T = link_placements(kin, q)
    hand = character.index("LeftHand")
    query = next(t for t in targets if t.GetPrim().GetName() == "LeftHand")
    skel_query = cache.GetSkelQuery(bindings[0].GetSkeleton())
    xforms = skel_query.ComputeSkinningTransforms(Usd.TimeCode(0))
    points = np.array(UsdGeom.Mesh(query.GetPrim()).GetPointsAttr().Get(), dtype=float)
    arr = Vt.Vec3fArray.FromNumpy(points.astype(np.float32))
    assert query.ComputeSkinnedPoints(xforms, arr, Usd.TimeCode(0))
    skinned = np.array(arr, dtype=float)
    rest = link_placements(kin, kin.neutral())
    expected = (points - rest[hand, :3, 3]) @ rest[hand, :3, :3] @ T[hand, :3, :3].T + T[hand, :3, 3]
    assert np.abs(skinned - expected).max() < 1e-5


def _cm_z_up_stage(tmp_path, src):
    """Reference a metre character into a centimetre, Z-up stage under a rotated, scaled Xform (like CesiumMan)."""
    stage = Usd.Stage.CreateNew(str(tmp_path / "cm_zup.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(30.0)  # same as the referenced layer, or USD rescales its times
    world = UsdGeom.Xform.Define(stage, "/World")
    xf = UsdGeom.Xform.Define(stage, "/World/Z_UP")
    xf.AddTranslateOp().Set(Gf.Vec3d(50.0, -20.0, 0.0))
    xf.AddRotateXOp().Set(90.0)
    xf.AddScaleOp().Set(Gf.Vec3f(100.0, 100.0, 100.0))
    prim = stage.DefinePrim("/World/Z_UP/Humanoid")
    prim.GetReferences().AddReference(str(src), "/Humanoid")
    stage.SetDefaultPrim(world.GetPrim())
    stage.Save()
    return open_stage(tmp_path / "cm_zup.usda")


def test_reads_other_units_and_up_axis(tmp_path):
    character, stage = _written(tmp_path, 54)
    kin = build_model(character)
    Q = _random_q(kin, np.random.default_rng(3), 3)
    write_motion(stage, kin, np.arange(3.0), Q, "/Humanoid/Animations/Random")
    src = save_stage_as(stage, tmp_path / "m.usda")
    cm = _cm_z_up_stage(tmp_path, src)
    back = read_character(cm)
    assert back.up_axis == "Z" and back.meters_per_skel_unit == pytest.approx(1.0)
    kin2 = build_model(back)
    times, Q2 = read_motion(cm, kin2)
    assert list(times) == [0.0, 1.0, 2.0]
    for f in range(3):
        dt, dr = max_errors(link_placements(kin2, Q2[f]), usdskel_world_m(cm, float(f)))
        assert dt < 2e-6 and dr < 2e-6
    # the world placement moved by 0.5 m in x and rotated +90 deg about x
    assert np.allclose(back.T_world_skel[:3, 3], [0.5, -0.2, 0.0])


def test_centimetre_skeleton(tmp_path):
    character, stage = _written(tmp_path, 40)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Humanoid/Skeleton"))
    for attr in (skel.GetRestTransformsAttr(), skel.GetBindTransformsAttr()):
        mats = [Gf.Matrix4d(m) for m in attr.Get()]
        for m in mats:
            m.SetTranslateOnly(m.ExtractTranslation() * 100.0)
        attr.Set(mats)
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Humanoid/Animations/Rest"))
    anim.GetTranslationsAttr().Set([t * 100.0 for t in anim.GetTranslationsAttr().Get()])
    back = read_character(stage)
    assert back.meters_per_skel_unit == pytest.approx(0.01)
    kin = build_model(back)
    dt, dr = max_errors(link_placements(kin, kin.neutral()), usdskel_world_m(stage))
    assert dt < TOL_M and dr < TOL_RAD
    assert np.allclose(back.links[0].T_parent_joint, character.links[0].T_parent_joint, atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_q_local_round_trip_property(seed):
    from modan_usd.character.pose import local_to_q, q_to_local

    kin = build_model(build_humanoid(48))
    Q = _random_q(kin, np.random.default_rng(seed), 4)
    t, quat = q_to_local(kin, Q)
    Q2 = local_to_q(kin, t, quat)
    err = max(np.linalg.norm(pin.difference(kin.model, a, b)) for a, b in zip(Q, Q2, strict=True))
    assert err < 1e-9


@pytest.mark.parametrize(("prim", "attr", "value", "fragment"), [
    ("/Humanoid/Links/Hips", "modan:mass", -7.0, "modan:mass -7 must be a finite number >= 0"),
    ("/Humanoid/Links/Hips", "modan:mass", float("nan"), "modan:mass nan must be a finite number >= 0"),
    ("/Humanoid/Links/Hips", "modan:diagonalInertia", Gf.Vec3f(float("nan"), 0.06, 0.06),
     "modan:diagonalInertia (nan, 0.06, 0.06) must be three finite numbers >= 0"),  # was a Pinocchio traceback
    ("/Humanoid/Links/Hips", "modan:principalAxes", Gf.Quatf(0.0, 0.0, 0.0, 0.0), "is not a rotation"),  # scipy's
    ("/Humanoid/Links/Spine", "modan:limit:rotX:high", -40.0, "low end above its high end"),
    ("/Humanoid", "modan:gravity", -9.8, "modan:gravity -9.8 must be a finite number >= 0"),
])
def test_values_no_computation_can_use_are_refused_but_still_checked(tmp_path, prim, attr, value, fragment):
    from modan_usd.errors import CharacterError
    from modan_usd.usd.consistency import check_stage

    stage = new_stage()
    write_character(stage, build_humanoid(40), with_meshes=False)
    stage.GetPrimAtPath(prim).GetAttribute(attr).Set(value)
    with pytest.raises(CharacterError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        read_character(stage)
    report = check_stage(stage)  # the checker reads without the refusal and reports the problem itself
    assert any(issue.severity == "error" for issue in report.issues)


@pytest.mark.parametrize(("damage", "fragment"), [
    ("nan", "has a non-finite transform at time 2, joint 'Hips/Spine'"),  # was numpy's "SVD did not converge"
    ("short", "translations holds 14 values at time 2 for the animation's 15 joints"),  # UsdSkel only warned
    ("huge", "has a translation beyond 1e+07 stage units (3e+38) at time 2, joint 'Hips'"),  # overflowed later
])
def test_a_damaged_animation_is_refused_where_it_is_read(tmp_path, damage, fragment):
    from modan_usd.errors import StageError
    from modan_usd.usd.render_io import read_render_data

    character = build_humanoid(40)
    kin = build_model(character)
    stage = new_stage()
    write_character(stage, character, with_meshes=True)
    Q = np.tile(kin.neutral(), (4, 1))
    write_motion(stage, kin, np.arange(4.0), Q, "/Humanoid/Animations/Clip")
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Humanoid/Animations/Clip"))
    if damage == "nan":
        rotations = list(anim.GetRotationsAttr().Get(2.0))
        rotations[1] = Gf.Quatf(float("nan"), 0.0, 0.0, 0.0)
        anim.GetRotationsAttr().Set(Vt.QuatfArray(rotations), 2.0)
    else:
        translations = list(anim.GetTranslationsAttr().Get(2.0))
        if damage == "short":
            translations = translations[:-1]
        else:
            translations[0] = Gf.Vec3f(3e38, 0.0, 0.0)
        anim.GetTranslationsAttr().Set(Vt.Vec3fArray(translations), 2.0)
    stage = open_stage(save_stage_as(stage, tmp_path / "damaged.usda"))
    pattern = fragment.replace("(", r"\(").replace(")", r"\)").replace("+", r"\+")
    with pytest.raises(StageError, match=pattern):
        read_motion(stage, kin)  # every solver command reads through here
    with pytest.raises(StageError, match=pattern):
        read_render_data(stage)  # the renderer's own UsdSkel path
