"""The Pinocchio model of a character: kinematics and dynamics come from Pinocchio.

Layout of the configuration ``q`` (size ``nq``) and velocity ``v`` (``nv``):
links in character order; a free root takes 7 entries of ``q`` (position in
m, then the quaternion x, y, z, w of the root's rotation relative to its rest
orientation) and 6 of ``v`` (linear then angular, local frame); a spherical
joint takes a quaternion (4) and 3 velocities; a revolute joint an angle (rad)
and its rate; a fixed link none (it becomes a Pinocchio frame on its parent's
joint, and its mass is added to that joint's body).

Every link has a Pinocchio frame of the same name whose placement ``oMf`` is
the link's joint frame in the world; use :func:`link_placements`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from modan_usd.character.model import Character


@dataclass(frozen=True, eq=False)
class KinematicModel:
    """A Pinocchio model plus the index maps between links and coordinates.

    Attributes:
        character: The description it was built from.
        model: The Pinocchio model (constant).
        frame_ids: (n_links,) Pinocchio frame id of each link.
        joint_ids: (n_links,) Pinocchio joint id moving each link (fixed links: the parent's).
        idx_q: (n_links,) first index of each link's joint in ``q`` (-1 for fixed).
        idx_v: (n_links,) first index of each link's joint in ``v`` (-1 for fixed).
    """

    character: Character
    model: pin.Model
    frame_ids: np.ndarray
    joint_ids: np.ndarray
    idx_q: np.ndarray
    idx_v: np.ndarray

    @property
    def nq(self) -> int:
        """Size of a configuration vector."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of a velocity vector."""
        return int(self.model.nv)

    def create_data(self) -> pin.Data:
        """A fresh Pinocchio workspace for this model."""
        return pin.Data(self.model)

    def neutral(self) -> np.ndarray:
        """The rest configuration (every joint at its rest transform)."""
        return pin.neutral(self.model)


def _placement(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def build_model(character: Character) -> KinematicModel:
    """Build the Pinocchio model of a character.

    Args:
        character: The character description.

    Returns:
        The model with its link/coordinate maps. Gravity points along minus
        the character's up axis with the environment's magnitude.
    """
    model = pin.Model()
    model.name = character.name
    n = len(character.links)
    frame_ids = np.zeros(n, dtype=int)
    joint_ids = np.zeros(n, dtype=int)
    idx_q = -np.ones(n, dtype=int)
    idx_v = -np.ones(n, dtype=int)
    # placement of each link's frame relative to the Pinocchio joint that carries it
    joint_M_link: list[pin.SE3] = []
    for i, link in enumerate(character.links):
        M_parent_link = _placement(link.T_parent_joint)
        if link.parent < 0:
            parent_joint, M_pj = 0, M_parent_link
        else:
            parent_joint = int(joint_ids[link.parent])
            M_pj = joint_M_link[link.parent] * M_parent_link
        inertia = pin.Inertia(float(link.mass_kg), np.asarray(link.com_m), np.asarray(link.inertia_kgm2))
        if link.joint_type == "fixed":
            joint_ids[i] = parent_joint
            joint_M_link.append(M_pj)
            model.appendBodyToJoint(parent_joint, inertia, M_pj)
            frame_ids[i] = model.addFrame(pin.Frame(link.name, parent_joint, M_pj, pin.FrameType.BODY))
            continue
        if link.joint_type == "free":
            jmodel = pin.JointModelFreeFlyer()
        elif link.joint_type == "spherical":
            jmodel = pin.JointModelSpherical()
        else:
            jmodel = pin.JointModelRevoluteUnaligned(np.asarray(link.axis, dtype=float))
        jid = model.addJoint(parent_joint, jmodel, M_pj, link.name)
        if link.joint_type == "revolute":
            iq = model.joints[jid].idx_q
            model.lowerPositionLimit[iq] = link.limit_low_rad[0]
            model.upperPositionLimit[iq] = link.limit_high_rad[0]
        if link.joint_type != "free":
            nv_j = model.joints[jid].nv
            iv = model.joints[jid].idx_v
            model.effortLimit[iv:iv + nv_j] = link.max_torque_nm
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        joint_ids[i] = jid
        joint_M_link.append(pin.SE3.Identity())
        idx_q[i] = model.joints[jid].idx_q
        idx_v[i] = model.joints[jid].idx_v
        frame_ids[i] = model.addFrame(pin.Frame(link.name, jid, pin.SE3.Identity(), pin.FrameType.BODY))
    model.gravity = pin.Motion(np.concatenate([-character.environment.gravity_mps2 * character.up_vector,
                                               np.zeros(3)]))
    for arr in (frame_ids, joint_ids, idx_q, idx_v):
        arr.setflags(write=False)
    return KinematicModel(character, model, frame_ids, joint_ids, idx_q, idx_v)


def link_placements(kin: KinematicModel, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
    """World transforms of every link's joint frame for one configuration.

    Args:
        kin: The kinematic model.
        q: (nq,) configuration.
        data: Optional workspace to reuse.

    Returns:
        (n_links, 4, 4) ``T_world_link`` with translations in m.
    """
    data = kin.create_data() if data is None else data
    pin.framesForwardKinematics(kin.model, data, np.asarray(q, dtype=float))
    return np.stack([data.oMf[int(f)].homogeneous for f in kin.frame_ids])
