"""Live NumPy views of a Pinocchio workspace's placements, ``data.oMi`` (joints) and ``data.oMf`` (frames).

Reading ``data.oMi[j]`` or ``data.oMf[f]`` costs a wrapper object and an
array per element and call. Both are contiguous vectors of SE3 values (a 3 x
3 rotation stored column-major, then the translation: 12 doubles each), so a
(n, 12) view gives every placement that Pinocchio last wrote in one array,
updated in place by forward kinematics. The layout is checked once per
process and kind against Pinocchio's own accessors on a scratch workspace;
a different layout raises ``RuntimeError``. The view shares the workspace's
memory: keep ``data`` alive while using it.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin

_checked: set[str] = set()


def _view(placements: object, n: int) -> np.ndarray:
    address = placements[0].rotation.__array_interface__["data"][0]  # type: ignore[index]
    buffer = (ctypes.c_double * (12 * n)).from_address(address)
    return np.frombuffer(buffer, dtype=float).reshape(n, 12)


def _table(model: pin.Model, data: pin.Data, kind: str) -> np.ndarray:
    n = int(model.njoints if kind == "oMi" else model.nframes)
    if kind not in _checked:
        scratch = pin.Data(model)
        table = _view(getattr(scratch, kind), n)
        pin.framesForwardKinematics(model, scratch,
                                    pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)))
        for k, M in enumerate(getattr(scratch, kind)):
            if not (np.array_equal(table[k, :9], M.rotation.ravel(order="F"))
                    and np.array_equal(table[k, 9:], M.translation)):
                raise RuntimeError(f"unexpected memory layout of pinocchio Data.{kind}")
        _checked.add(kind)
    return _view(getattr(data, kind), n)


def joint_table(model: pin.Model, data: pin.Data) -> np.ndarray:
    """(njoints, 12) view of ``data.oMi``: ``R`` column-major (9 values), then ``t`` (3, m)."""
    return _table(model, data, "oMi")


def frame_table(model: pin.Model, data: pin.Data) -> np.ndarray:
    """(nframes, 12) view of ``data.oMf``: ``R`` column-major (9 values), then ``t`` (3, m)."""
    return _table(model, data, "oMf")


def homogeneous(rows: np.ndarray) -> np.ndarray:
    """(..., 12) rows of a table as (..., 4, 4) homogeneous matrices ``[[R, t], [0, 1]]``."""
    T = np.zeros(rows.shape[:-1] + (4, 4))
    T[..., :3, :3] = rows[..., :9].reshape(rows.shape[:-1] + (3, 3)).swapaxes(-1, -2)
    T[..., :3, 3] = rows[..., 9:]
    T[..., 3, 3] = 1.0
    return T
