"""Unit meshes for overlays and instance transforms that place them (numpy, no GL).

Each primitive is ``(positions, normals, indices)`` with float32 (V, 3)
arrays and uint32 triangle indices: a unit sphere at the origin, a unit
cylinder and a unit cone along +Z from z = 0 to z = 1.
"""

from __future__ import annotations

import numpy as np

Primitive = tuple[np.ndarray, np.ndarray, np.ndarray]


def sphere(rings: int = 10, segments: int = 16) -> Primitive:
    """A UV sphere of radius 1."""
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2 * np.pi, segments + 1)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    p = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
    idx = []
    for r in range(rings):
        for s in range(segments):
            a, b = r * (segments + 1) + s, (r + 1) * (segments + 1) + s
            idx += [a, b, a + 1, a + 1, b, b + 1]
    return p.astype(np.float32), p.astype(np.float32), np.array(idx, dtype=np.uint32)


def _ring(segments: int) -> tuple[np.ndarray, np.ndarray]:
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    return np.cos(phi), np.sin(phi)


def cylinder(segments: int = 12) -> Primitive:
    """A capped cylinder of radius 1 from z = 0 to z = 1."""
    c, s = _ring(segments)
    zeros, ones = np.zeros(segments), np.ones(segments)
    side_p = np.concatenate([np.stack([c, s, zeros], 1), np.stack([c, s, ones], 1)])
    side_n = np.concatenate([np.stack([c, s, zeros], 1)] * 2)
    caps_p = np.concatenate([[[0, 0, 0]], np.stack([c, s, zeros], 1), [[0, 0, 1]], np.stack([c, s, ones], 1)])
    caps_n = np.concatenate([np.tile([0, 0, -1.0], (segments + 1, 1)), np.tile([0, 0, 1.0], (segments + 1, 1))])
    idx = []
    for k in range(segments):
        n = (k + 1) % segments
        idx += [k, n, segments + k, n, segments + n, segments + k]
    base = 2 * segments
    for k in range(segments):
        n = (k + 1) % segments
        idx += [base, base + 1 + n, base + 1 + k]
        top = base + segments + 1
        idx += [top, top + 1 + k, top + 1 + n]
    return (np.concatenate([side_p, caps_p]).astype(np.float32), np.concatenate([side_n, caps_n]).astype(np.float32),
            np.array(idx, dtype=np.uint32))


def cone(segments: int = 16) -> Primitive:
    """A capped cone of base radius 1 at z = 0 and tip at z = 1."""
    c, s = _ring(segments)
    norm = 1.0 / np.sqrt(2.0)
    side_p = np.concatenate([np.stack([c, s, np.zeros(segments)], 1), np.tile([0, 0, 1.0], (segments, 1))])
    side_n = np.concatenate([np.stack([c * norm, s * norm, np.full(segments, norm)], 1)] * 2)
    cap_p = np.concatenate([[[0, 0, 0]], np.stack([c, s, np.zeros(segments)], 1)])
    cap_n = np.tile([0, 0, -1.0], (segments + 1, 1))
    idx = []
    for k in range(segments):
        n = (k + 1) % segments
        idx += [k, n, segments + k]
        idx += [2 * segments, 2 * segments + 1 + n, 2 * segments + 1 + k]
    return (np.concatenate([side_p, cap_p]).astype(np.float32), np.concatenate([side_n, cap_n]).astype(np.float32),
            np.array(idx, dtype=np.uint32))


def sphere_instances(spheres: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms of unit spheres from (N, 4) centre and radius."""
    M = np.zeros((len(spheres), 4, 4), dtype=np.float32)
    M[:, 0, 0] = M[:, 1, 1] = M[:, 2, 2] = spheres[:, 3]
    M[:, :3, 3], M[:, 3, 3] = spheres[:, :3], 1.0
    return M


def segment_instances(segments: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms taking the unit cylinder or cone onto (N, 7) start, end, radius."""
    a, b, r = segments[:, :3].astype(float), segments[:, 3:6].astype(float), segments[:, 6].astype(float)
    axis = b - a
    length = np.linalg.norm(axis, axis=1)
    z = axis / np.where(length > 0, length, 1.0)[:, None]
    helper = np.where(np.abs(z[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    M = np.zeros((len(segments), 4, 4))
    M[:, :3, 0], M[:, :3, 1], M[:, :3, 2] = x * r[:, None], y * r[:, None], axis
    M[:, :3, 3], M[:, 3, 3] = a, 1.0
    return M.astype(np.float32)


def grid_lines(centre: np.ndarray, up_axis: str, half_extent_m: float, spacing_m: float) -> np.ndarray:
    """(N, 2, 3) ground-grid segments through multiples of ``spacing_m``, on the plane up = 0."""
    u, v = (0, 2) if up_axis == "Y" else (0, 1)
    ticks_u = np.arange(np.floor((centre[u] - half_extent_m) / spacing_m),
                        np.ceil((centre[u] + half_extent_m) / spacing_m) + 1) * spacing_m
    ticks_v = np.arange(np.floor((centre[v] - half_extent_m) / spacing_m),
                        np.ceil((centre[v] + half_extent_m) / spacing_m) + 1) * spacing_m
    segs = []
    for t in ticks_u:
        a, b = np.zeros(3), np.zeros(3)
        a[u], b[u], a[v], b[v] = t, t, ticks_v[0], ticks_v[-1]
        segs.append((a, b))
    for t in ticks_v:
        a, b = np.zeros(3), np.zeros(3)
        a[v], b[v], a[u], b[u] = t, t, ticks_u[0], ticks_u[-1]
        segs.append((a, b))
    return np.array(segs, dtype=np.float32)
