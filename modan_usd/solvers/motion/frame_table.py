"""A live NumPy view of a Pinocchio workspace's frame placements ``data.oMf``.

Reading ``data.oMf[f].homogeneous`` costs a few microseconds per frame and
call (an SE3 wrapper and a fresh 4 x 4 array); the sweep reads four link
placements per motion frame. ``data.oMf`` is one contiguous array of SE3
values (a 3 x 3 rotation stored column-major, then the translation: 12
doubles each), so a (nframes, 12) view of it gives every placement that
Pinocchio last wrote (``getFrameJacobian`` writes its frame's) by one
fancy index. The layout is checked once per process against Pinocchio's own
accessors.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin

_checked: set[int] = set()


def _view(model: pin.Model, data: pin.Data) -> np.ndarray:
    n = int(model.nframes)
    address = data.oMf[0].rotation.__array_interface__["data"][0]
    buffer = (ctypes.c_double * (12 * n)).from_address(address)
    return np.frombuffer(buffer, dtype=float).reshape(n, 12)


def _check(model: pin.Model) -> None:
    data = pin.Data(model)
    table = _view(model, data)
    pin.framesForwardKinematics(model, data, pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)))
    for f in range(int(model.nframes)):
        placement = data.oMf[f]
        if not (np.array_equal(table[f, :9], placement.rotation.ravel(order="F"))
                and np.array_equal(table[f, 9:], placement.translation)):
            raise RuntimeError("unexpected memory layout of pinocchio Data.oMf")
    _checked.add(id(model))


def frame_table(model: pin.Model, data: pin.Data) -> np.ndarray:
    """(nframes, 12) view of ``data.oMf``: ``R`` column-major (9 values), then ``t`` (3, m).

    The view shares the workspace's memory (keep ``data`` alive while using it). The layout is
    checked once per model against ``data.oMf[f].rotation`` and ``.translation`` on a scratch
    workspace; a different layout raises ``RuntimeError``.
    """
    if id(model) not in _checked:
        _check(model)
    return _view(model, data)


def homogeneous(rows: np.ndarray) -> np.ndarray:
    """(..., 12) rows of :func:`frame_table` as (..., 4, 4) homogeneous matrices ``[[R, t], [0, 1]]``."""
    T = np.zeros(rows.shape[:-1] + (4, 4))
    T[..., :3, :3] = rows[..., :9].reshape(rows.shape[:-1] + (3, 3)).swapaxes(-1, -2)
    T[..., :3, 3] = rows[..., 9:]
    T[..., 3, 3] = 1.0
    return T
