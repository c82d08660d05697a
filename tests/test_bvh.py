"""BVH parsing, writing, forward kinematics and import, checked against hand-made files and an independent FK."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from modan_usd import build_model, link_placements
from modan_usd.reuse.bvh import BvhError, format_bvh, parse_bvh, read_bvh
from modan_usd.reuse.bvh_import import import_bvh, link_names
from modan_usd.reuse.bvh_kinematics import euler_matrices, euler_quaternions, world_transforms
from modan_usd.reuse.bvh_units import CMU_METERS_PER_UNIT
from modan_usd.reuse.kinematics import link_positions
from tests.conftest import shared_file

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Chest
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Xrotation Yrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
  JOINT Leg {
    OFFSET 3 -2 0
    CHANNELS 6 Xposition Yposition Zposition Yrotation Zrotation Xrotation
    End Site
    {
      OFFSET 0 -8 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 90 2   0 0 0   90 0 0   3 -2 0   0 0 0
1 90 2   90 0 0  0 0 0    3 -2 0   0 0 45
"""


def independent_fk(bvh):
    """Joint world positions, one frame and one joint at a time, with scipy's Euler angles (no shared code)."""
    out = np.zeros((bvh.n_frames, len(bvh.joints), 3))
    for f in range(bvh.n_frames):
        values = list(bvh.motion[f])
        R_world, p_world = [], []
        for joint in bvh.joints:
            t = np.array(joint.offset, dtype=float)
            axes, angles = "", []
            for channel in joint.channels:
                v = values.pop(0)
                if channel.endswith("position"):
                    t["XYZ".index(channel[0])] = v
                else:
                    axes += channel[0]
                    angles.append(v)
            R = Rotation.from_euler(axes, angles, degrees=True).as_matrix() if axes else np.eye(3)
            if joint.parent < 0:
                R_world.append(R)
                p_world.append(t)
            else:
                R_world.append(R_world[joint.parent] @ R)
                p_world.append(p_world[joint.parent] + R_world[joint.parent] @ t)
        out[f] = p_world
    return out


def test_parses_channels_offsets_end_sites_tabs_and_braces_on_one_line():
    bvh = parse_bvh(SMALL, "small.bvh")
    assert bvh.names == ("Hips", "Chest", "Leg")
    assert bvh.parents.tolist() == [-1, 0, 0]
    assert bvh.joints[0].rotation_order == "ZXY" and bvh.joints[1].rotation_order == "XYZ"
    assert bvh.joints[2].has_position and bvh.joints[2].rotation_order == "YZX"
    assert bvh.joints[1].end_sites.tolist() == [[0.0, 5.0, 0.0]]
    assert bvh.n_frames == 2 and bvh.n_channels == 15 and bvh.frame_time_s == pytest.approx(0.04)
    assert bvh.fps == 25.0


def test_forward_kinematics_by_hand():
    bvh = parse_bvh(SMALL)
    _, p = world_transforms(bvh)
    assert np.allclose(p[0], [[1, 90, 2], [1, 100, 2], [4, 88, 2]])  # no root rotation in frame 0
    # frame 1: the root turns 90 deg about Z, so the chest offset (0, 10, 0) points along -X
    assert np.allclose(p[1, 1], [-9, 90, 2])
    assert np.allclose(p[1, 2], [1 + 2, 90 + 3, 2])  # the leg's position channels (3, -2, 0) turned too
    assert np.allclose(p, independent_fk(bvh))


@pytest.mark.parametrize("order", ["ZYX", "XZY", "YXZ", "ZXY", "XYZ", "YZX", "ZXZ"])
def test_euler_conventions_match_scipy_intrinsic(order):
    angles = np.random.default_rng(1).uniform(-180, 180, (50, 3))
    expected = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    assert np.allclose(euler_matrices(angles, order), expected, atol=1e-12)
    assert np.allclose(Rotation.from_quat(euler_quaternions(angles, order)).as_matrix(), expected, atol=1e-12)


def test_write_then_parse_gives_the_same_file():
    bvh = parse_bvh(SMALL)
    again = parse_bvh(format_bvh(bvh))
    assert again.names == bvh.names and again.parents.tolist() == bvh.parents.tolist()
    assert np.allclose(again.motion, bvh.motion) and again.frame_time_s == pytest.approx(bvh.frame_time_s)
    assert all(np.allclose(a.offset, b.offset) and a.channels == b.channels and np.allclose(a.end_sites, b.end_sites)
               for a, b in zip(again.joints, bvh.joints, strict=True))


def test_crlf_namespaces_and_spaces_in_names():
    text = SMALL.replace("Hips", "mixamorig:Hips").replace("Chest", "mixamorig:Spine").replace("\n", "\r\n")
    bvh = parse_bvh(text)
    assert bvh.names[:2] == ("mixamorig:Hips", "mixamorig:Spine")
    assert link_names(bvh.names) == ["Hips", "Spine", "Leg"]
    assert link_names(["a b", "1x", "a:b", "c:b"]) == ["a_b", "_1x", "a_b_1", "c_b"]


@pytest.mark.parametrize(("edit", "fragments"), [
    (lambda t: t[: t.index("1 90 2   90")], ["line 27", "ends after 1 of the 2 frames"]),
    (lambda t: t[: t.index("JOINT Leg")], ["ends inside the hierarchy"]),
    (lambda t: t.replace("1 90 2   90 0 0  0 0 0    3 -2 0   0 0 45", "1 90 2 90 0 0 0 0 0 3 -2 0 0 0"),
     ["line 28", "frame 1 has 14 values", "declares 15 channels"]),
    (lambda t: t.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 4 Xrotation Yrotation Zrotation"),
     ["line 9", "declares 4 channels but lists 3"]),
    (lambda t: t.replace("CHANNELS 3 Xrotation", "CHANNELS 3 Wrotation"), ["line 9", "'Wrotation' is not a channel"]),
    (lambda t: t.replace("1 90 2   0 0 0", "1 90 x   0 0 0"), ["line 27", "'x' is not a number"]),
    (lambda t: t.replace("Frames: 2", "Frames: 3"), ["ends after 2 of the 3 frames"]),
    (lambda t: t.replace("MOTION", "MOTON"), ["line 24", "unexpected 'MOTON'"]),
    (lambda t: t[: t.index("MOTION")], ["no MOTION section", "truncated"]),
    (lambda t: t.replace("JOINT Leg", "JOINT Chest"), ["line 15", "'Chest' is used twice"]),
])
def test_bad_files_give_one_clear_error_with_the_line(edit, fragments):
    with pytest.raises(BvhError) as err:
        parse_bvh(edit(SMALL), "bad.bvh")
    text = str(err.value)
    assert "\n" not in text and text.startswith("bad.bvh")
    for fragment in fragments:
        assert fragment in text, (fragment, text)


def _cmu():
    return read_bvh(shared_file("bvh/cmu_01_01.bvh"))


def test_cmu_file_is_what_its_readme_says():
    bvh = _cmu()
    assert len(bvh.joints) == 31 and bvh.n_frames == 2752 and bvh.fps == 120.0
    assert bvh.joints[1].rotation_order == "ZYX" and len(bvh.joints[0].channels) == 6
    assert bvh.motion[0, 1] == pytest.approx(17.87, abs=0.05)


def test_cmu_imports_at_human_height_with_feet_near_the_ground():
    imp = import_bvh(_cmu(), skip_first_frame=True, name="cmu")
    assert imp.units.name == "CMU units" and imp.units.meters_per_unit == pytest.approx(CMU_METERS_PER_UNIT)
    assert "CMU" in imp.units.reason
    assert imp.height_m == pytest.approx(1.7, abs=0.08)
    assert len(imp.times) == 2751 and np.isfinite(imp.Q).all()
    kin = build_model(imp.character)
    feet = [imp.character.index(n) for n in ("LeftToeBase", "RightToeBase", "LeftFoot", "RightFoot")]
    heights = link_positions(kin, imp.Q, feet)[..., 1]
    assert 0.0 < heights.min() < 0.06  # the toes reach to a few cm above the floor
    assert np.median(heights.min(axis=1)) < 0.12  # a foot is on the ground most of the time
    roles = {link.name: link.role for link in imp.character.links}
    assert roles["LeftUpLeg"] == "thigh_l" and roles["LowerBack"] == "spine_lower" and roles["LHipJoint"] == ""
    assert imp.character.total_mass_kg == pytest.approx(22 * imp.height_m ** 2, rel=1e-9)


def test_cmu_import_and_pinocchio_fk_agree_with_the_bvh_own_fk():
    bvh = _cmu()
    imp = import_bvh(bvh)
    kin = build_model(imp.character)
    frames = [0, 1, 700, 1500, 2751]
    expected = independent_fk(bvh.with_frames(np.array(frames))) * imp.units.meters_per_unit
    for k, f in enumerate(frames):
        T = link_placements(kin, imp.Q[f])
        assert np.abs(T[:, :3, 3] - expected[k]).max() < 1e-9


def test_units_are_guessed_and_reported():
    metres = parse_bvh(SMALL.replace("OFFSET 0 10 0", "OFFSET 0 0.5 0").replace("OFFSET 3 -2 0", "OFFSET 0.1 -0.1 0")
                       .replace("OFFSET 0 -8 0", "OFFSET 0 -0.4 0").replace(" 90 ", " 0.9 "))
    assert import_bvh(metres).units.name == "metres"
    mixamo = parse_bvh(SMALL.replace("Hips", "mixamorig:Hips"))
    imp = import_bvh(mixamo)
    assert imp.units.meters_per_unit == 0.01 and "Mixamo" in imp.units.reason
    given = import_bvh(parse_bvh(SMALL), scale=0.02)
    assert given.units.name == "given" and given.character.links[1].T_parent_joint[1, 3] == pytest.approx(0.2)
    tall = import_bvh(parse_bvh(SMALL), height_m=1.8)
    assert tall.height_m == pytest.approx(1.8)


def test_skip_first_frame_and_resampling():
    bvh = parse_bvh(SMALL)
    assert len(import_bvh(bvh, skip_first_frame=True).times) == 1
    resampled = import_bvh(bvh, fps=100.0)
    assert resampled.fps == 100.0 and len(resampled.times) == 5 and resampled.notes
    with pytest.raises(BvhError):
        parse_bvh(SMALL.replace("Frames: 2", "Frames: 0"))


def test_position_channels_replace_offsets_and_varying_ones_are_reported():
    text = SMALL.replace("OFFSET 3 -2 0", "OFFSET 0 0 0")  # the Leg's 6 channels carry (3, -2, 0)
    bvh = parse_bvh(text)
    _, p = world_transforms(bvh)
    assert np.allclose(p[0, 2], [4, 88, 2])
    imp = import_bvh(bvh, scale=0.01)
    assert np.allclose(imp.character.link("Leg").T_parent_joint[:3, 3], [0.03, -0.02, 0.0]) and not imp.notes
    stretchy = parse_bvh(text.replace("90 0 0   3 -2 0   0 0 0", "90 0 0   3 -2.5 0   0 0 0"))
    assert any("position channels vary" in note for note in import_bvh(stretchy, scale=0.01).notes)
