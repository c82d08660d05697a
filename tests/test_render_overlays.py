"""Overlay geometry and scene state without GL: joints, centre of mass, pins, contacts, forces, trails."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from test_render_support import humanoid_stage

from modan_usd import build_model
from modan_usd.errors import InputError
from modan_usd.usd.motion_io import read_motion
from modan_usd.usd.render_io import read_render_data

pytest.importorskip("modan_usd_viewer.scene")
from modan_usd_viewer import primitives  # noqa: E402
from modan_usd_viewer.overlays import OVERLAY_NAMES, Overlays, build_overlays, ghost_times, trail_times  # noqa: E402
from modan_usd_viewer.scene import ContactForces, Scene  # noqa: E402


@pytest.fixture(scope="module")
def walk():
    stage, character = humanoid_stage(54, frames=12, pins=True)
    return stage, character, Scene.from_render_data(read_render_data(stage))


def test_parse_names_and_errors():
    o = Overlays.parse("joints, com,trails")
    assert o.names == ("joints", "com", "trails") and not o.pins
    assert Overlays.parse("none").names == () and Overlays.parse("").names == ()
    assert Overlays.parse(",".join(OVERLAY_NAMES)).names == OVERLAY_NAMES
    with pytest.raises(InputError, match="overlay 'skin' does not exist; overlays are: joints, com"):
        Overlays.parse("joints,skin")


def test_centre_of_mass_equals_pinocchio(walk):
    stage, character, scene = walk
    kin = build_model(character)
    times, Q = read_motion(stage, kin, np.array([0.0, 5.0, 7.5]))
    data = kin.create_data()
    for t, q in zip(times, Q, strict=True):
        assert np.allclose(scene.center_of_mass(t)[0], pin.centerOfMass(kin.model, data, q), atol=1e-5)


def test_joint_and_bone_overlays_sit_on_the_joints(walk):
    _, character, scene = walk
    scene.overlays = Overlays.parse("joints")
    geo = build_overlays(scene, 3.0).arrays()
    joints = scene.joint_positions(3.0)[0]
    assert np.allclose(geo["spheres"][:, :3], joints, atol=1e-6)
    assert len(geo["cylinders"]) == len(character.links) - 1  # one bone per non-root joint
    assert np.allclose(geo["spheres"][:, 3], 0.012 * scene.size_m())


def test_pins_targets_and_contacts(walk):
    _, _, scene = walk
    scene.overlays = Overlays.parse("pins,contacts")
    geo = build_overlays(scene, 2.0).arrays()
    pose = scene.pose_at(2.0)[0]
    hand = scene.tracks[0].names.index("LeftHand")
    p_pin = pose.T_world_joint[hand, :3, :3] @ [0.05, 0.0, 0.0] + pose.T_world_joint[hand, :3, 3]
    assert np.allclose(geo["spheres"][0, :3], p_pin, atol=1e-6)  # the held point
    assert np.allclose(geo["spheres"][1, :3], [0.4, 1.1, 0.3], atol=1e-6)  # its target
    assert np.allclose(geo["lines"][0], [p_pin, [0.4, 1.1, 0.3]], atol=1e-6)
    disc = geo["cylinders"][0]
    assert disc[1] == pytest.approx(0.0) and disc[4] > 0  # the contact's disc lies on the ground (y = 0)


def test_contact_forces_are_arrows_scaled_by_body_weight(walk):
    _, character, scene = walk
    scene.overlays = Overlays.parse("contacts")
    weight = character.total_mass_kg * 9.80665
    scene.contact_forces = ContactForces(np.array([0.0, 1.0]), np.zeros((2, 1, 3)),
                                         np.array([[[0.0, weight, 0.0]], [[0.0, 0.0, 0.0]]]))
    geo = build_overlays(scene, 0.2).arrays()  # nearest force sample: t = 0
    tip = geo["cones"][0, 3:6]
    assert np.allclose(tip, [0.0, scene.size_m(), 0.0])  # body weight draws one character height long
    assert len(build_overlays(scene, 0.9).arrays()["cones"]) == 0  # zero forces are not drawn
    scene.contact_forces = None


def test_trails_follow_leaf_joints_and_ghosts_are_offsets(walk):
    _, _, scene = walk
    scene.overlays = Overlays.parse("trails,ghosts", trail_window=4.0)
    geo = build_overlays(scene, 6.5).arrays()
    leaves = scene.leaf_joints(0)
    times = trail_times(6.5, 4.0)
    assert times.tolist() == [2.5, 3.0, 4.0, 5.0, 6.0, 6.5]
    assert len(geo["lines"]) == len(leaves) * (len(times) - 1)
    end = scene.joint_positions(6.5)[0][leaves[0]]
    assert np.allclose(geo["lines"][len(times) - 2, 1], end)  # the trail ends at the joint now
    assert geo["line_colors"][0, 3] < geo["line_colors"][len(times) - 2, 3]  # older is fainter
    assert ghost_times(scene, 6.0) == (-2.0, 2.0, 10.0, 14.0)


def test_instance_transforms_place_unit_primitives():
    M = primitives.segment_instances(np.array([[1.0, 2.0, 3.0, 1.0, 2.0, 5.0, 0.5]]))[0]
    assert np.allclose(M @ [0, 0, 0, 1], [1, 2, 3, 1]) and np.allclose(M @ [0, 0, 1, 1], [1, 2, 5, 1])
    assert np.isclose(np.linalg.norm(M[:3, 0]), 0.5)
    S = primitives.sphere_instances(np.array([[1.0, 0.0, 0.0, 2.0]]))[0]
    assert np.allclose(S @ [0, 0, 1, 1], [1, 0, 2, 1])
    grid = primitives.grid_lines(np.zeros(3), "Z", 1.0, 0.5)
    assert np.allclose(grid[..., 2], 0.0) and len(grid) == 10
