"""The projection's compiled contact rows against a plain NumPy construction of the same rows."""

from __future__ import annotations

import numpy as np
import pytest

from modan_usd.solvers.motion.projection import contact_rows


def _reference(J_points, p_points, targets, frames, u, ground_m, on_ground, ground):
    per_frame = []
    for f in range(J_points.shape[0]):
        J, e = [], []
        if frames[f]:
            for p in range(J_points.shape[1]):
                if not np.isnan(targets[f, p, 0]):
                    J.extend(J_points[f, p])
                    e.extend(p_points[f, p] - targets[f, p])
                elif ground and on_ground[p] and p_points[f, p, u] - ground_m < 0.0:
                    J.append(J_points[f, p, u])
                    e.append(p_points[f, p, u] - ground_m)
        per_frame.append((J, e))
    todo = np.array([f for f, (J, _) in enumerate(per_frame) if J], dtype=int)
    width = max((len(per_frame[f][0]) for f in todo), default=0)
    nv = J_points.shape[3]
    Jb, eb = np.zeros((todo.size, width, nv)), np.zeros((todo.size, width))
    for t, f in enumerate(todo):
        J, e = per_frame[f]
        Jb[t, :len(J)], eb[t, :len(e)] = J, e
    return todo, Jb, eb


@pytest.mark.parametrize("ground", [True, False])
def test_contact_rows_are_the_planted_and_ground_rows_packed(ground):
    rng = np.random.default_rng(3)
    F, P, nv = 9, 5, 11
    J_points = rng.normal(size=(F, P, 3, nv))
    p_points = rng.normal(scale=0.05, size=(F, P, 3))
    targets = np.where(rng.random((F, P, 1)) < 0.4, p_points + rng.normal(scale=1e-3, size=(F, P, 3)), np.nan)
    targets[4] = np.nan  # a frame with no planted point
    frames = rng.random(F) < 0.8
    frames[4] = True
    on_ground = np.array([True, True, False, True, True])
    up = np.array([0.0, 0.0, 1.0])
    rows = contact_rows(J_points, p_points, targets, frames, up, 0.0, on_ground, ground=ground)
    todo, J, error = _reference(J_points, p_points, targets, frames, 2, 0.0, on_ground, ground)
    assert np.array_equal(rows.frames, todo)
    assert np.array_equal(rows.J, J) and np.array_equal(rows.error, error)
    assert rows.worst_m == (np.abs(error).max() if error.size else 0.0)
