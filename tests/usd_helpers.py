"""Helpers shared by the USD tests: UsdSkel as the judge of transforms."""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from modan_usd.usd.character_reader import read_skeleton, to_numpy


def usdskel_world_m(stage: Usd.Stage, time: float | None = None) -> np.ndarray:
    """UsdSkel's own joint world transforms, translations converted to metres, (n, 4, 4)."""
    skel = read_skeleton(stage)
    query = UsdSkel.Cache().GetSkelQuery(skel.skeleton)
    code = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    W = to_numpy(query.ComputeJointWorldTransforms(UsdGeom.XformCache(code), False))
    W[:, :3, :3] /= np.linalg.norm(W[:, :3, :3], axis=-2, keepdims=True)
    W[:, :3, 3] *= UsdGeom.GetStageMetersPerUnit(stage)
    return W


def max_errors(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """Largest translation difference (m) and rotation angle difference (rad) between transform stacks."""
    dt = float(np.abs(A[..., :3, 3] - B[..., :3, 3]).max())
    R = np.einsum("...ji,...jk->...ik", A[..., :3, :3], B[..., :3, :3])
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    return dt, float(np.arccos(cos).max())
