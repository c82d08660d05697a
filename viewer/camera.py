"""Camera maths without GL: view and projection matrices, framing, USD cameras.

A :class:`Camera` follows USD and OpenGL: it looks along its local -Z with +Y
up. ``window`` is the view window (left, right, bottom, top) at unit
distance for a perspective camera, in metres for an orthographic one, as
``Gf.Frustum`` holds it. Matrices are column-vector 4x4 mapping world metres
to OpenGL clip space (depth -1..1).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from modan_usd_viewer.pose import bracket, interpolate_rigid

if TYPE_CHECKING:
    from modan_usd.usd.render_io import CameraData

UP_VECTORS = {"Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}
FRONT_VECTORS = {"Y": np.array([0.0, 0.0, 1.0]), "Z": np.array([0.0, -1.0, 0.0])}
"""Where a character faces by convention: +Z in Y-up worlds, -Y in Z-up worlds (a Y-up asset turned up)."""


@dataclass(frozen=True, eq=False)
class Camera:
    """A camera in world metres.

    Attributes:
        T_world_cam: 4x4 rigid camera-to-world transform.
        window: (4,) left, right, bottom, top (unit distance, or metres when orthographic).
        near_m: Near clipping distance, m.
        far_m: Far clipping distance, m.
        orthographic: Orthographic instead of perspective projection.
        name: The USD prim path, or ``""`` for a computed camera.
    """

    T_world_cam: np.ndarray
    window: np.ndarray
    near_m: float = 0.05
    far_m: float = 100.0
    orthographic: bool = False
    name: str = ""

    @property
    def eye_m(self) -> np.ndarray:
        """Camera position in the world, m."""
        return np.asarray(self.T_world_cam)[:3, 3]

    @property
    def aspect(self) -> float:
        """Width over height of the window."""
        w = np.asarray(self.window)
        return float((w[1] - w[0]) / (w[3] - w[2]))

    def conformed(self, aspect: float) -> Camera:
        """The camera with its window grown to an image aspect ratio (the whole window stays visible)."""
        return replace(self, window=conform_window(self.window, aspect))


def conform_window(window: np.ndarray, aspect: float) -> np.ndarray:
    """Grow a window about its centre to width/height ``aspect`` (USD's ``CameraUtilFit``)."""
    left, right, bottom, top = np.asarray(window, dtype=float)
    width, height = right - left, top - bottom
    if width / height < aspect:
        grow = 0.5 * (height * aspect - width)
        left, right = left - grow, right + grow
    else:
        grow = 0.5 * (width / aspect - height)
        bottom, top = bottom - grow, top + grow
    return np.array([left, right, bottom, top])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Camera-to-world transform of a camera at ``eye`` looking at ``target``.

    Raises:
        ValueError: When ``eye`` equals ``target`` or the view is along ``up``.
    """
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    back = eye - target
    if np.linalg.norm(back) < 1e-12:
        raise ValueError("camera eye and target coincide")
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("camera looks along its up vector")
    right /= np.linalg.norm(right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, np.cross(back, right), back, eye
    return T


def perspective_window(fov_y_rad: float, aspect: float) -> np.ndarray:
    """Symmetric window of a vertical field of view."""
    top = np.tan(0.5 * fov_y_rad)
    return np.array([-top * aspect, top * aspect, -top, top])


def view_matrix(camera: Camera) -> np.ndarray:
    """World-to-camera matrix."""
    T = np.asarray(camera.T_world_cam, dtype=float)
    V = np.eye(4)
    V[:3, :3] = T[:3, :3].T
    V[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return V


def projection_matrix(camera: Camera) -> np.ndarray:
    """Camera-to-clip matrix (``glFrustum`` / ``glOrtho`` of the window)."""
    left, right, bottom, top = np.asarray(camera.window, dtype=float)
    n, f = float(camera.near_m), float(camera.far_m)
    P = np.zeros((4, 4))
    if camera.orthographic:
        P[0, 0], P[1, 1], P[2, 2] = 2 / (right - left), 2 / (top - bottom), -2 / (f - n)
        P[0, 3], P[1, 3] = -(right + left) / (right - left), -(top + bottom) / (top - bottom)
        P[2, 3], P[3, 3] = -(f + n) / (f - n), 1.0
        return P
    lo_x, hi_x, lo_y, hi_y = left * n, right * n, bottom * n, top * n
    P[0, 0], P[1, 1] = 2 * n / (hi_x - lo_x), 2 * n / (hi_y - lo_y)
    P[0, 2], P[1, 2] = (hi_x + lo_x) / (hi_x - lo_x), (hi_y + lo_y) / (hi_y - lo_y)
    P[2, 2], P[2, 3], P[3, 2] = -(f + n) / (f - n), -2 * f * n / (f - n), -1.0
    return P


def view_projection(camera: Camera) -> np.ndarray:
    """World-to-clip matrix."""
    return projection_matrix(camera) @ view_matrix(camera)


def project(camera: Camera, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates of world points (x right, y down from the top-left corner; pixel centres at .5).

    Returns:
        (..., 3): x, y in pixels and the clip-space depth.
    """
    p = np.asarray(points, dtype=float)
    clip = np.concatenate([p, np.ones((*p.shape[:-1], 1))], axis=-1) @ view_projection(camera).T
    ndc = clip[..., :3] / clip[..., 3:4]
    x = (ndc[..., 0] + 1) * 0.5 * width
    y = (1 - ndc[..., 1]) * 0.5 * height
    return np.stack([x, y, ndc[..., 2]], axis=-1)


def frame_bounds(lo: np.ndarray, hi: np.ndarray, *, up_axis: str = "Y", aspect: float = 16 / 9,
                 fov_y_deg: float = 30.0, azimuth_deg: float = 30.0, elevation_deg: float = 12.0,
                 margin: float = 1.08) -> Camera:
    """A perspective camera that fits an axis-aligned box, seen from the front three-quarters.

    The camera looks at the box centre from the character's front (see
    ``FRONT_VECTORS``) turned by ``azimuth_deg`` about the up axis and raised
    by ``elevation_deg``; its distance is the smallest at which every corner
    of the box lies inside the window shrunk by ``margin``.

    Args:
        lo: (3,) box minimum, m.
        hi: (3,) box maximum, m.
        up_axis: ``"Y"`` or ``"Z"``.
        aspect: Image width over height.
        fov_y_deg: Vertical field of view, degrees.
        azimuth_deg: Turn about the up axis from the front, degrees.
        elevation_deg: Height of the view above the horizon, degrees.
        margin: Factor >= 1 of empty border.

    Returns:
        The camera, with near and far planes around the box.
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    up, front = UP_VECTORS[up_axis], FRONT_VECTORS[up_axis]
    side = np.cross(up, front)
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    back = np.cos(el) * (np.cos(az) * front + np.sin(az) * side) + np.sin(el) * up
    centre = 0.5 * (lo + hi)
    T = look_at(centre + back, centre, up)
    window = perspective_window(np.radians(fov_y_deg), aspect)
    tan_x, tan_y = window[1] / margin, window[3] / margin
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    local = (corners - centre) @ T[:3, :3]  # right, up, back components
    distance = float(np.max(np.maximum(local[:, 2] + np.abs(local[:, 0]) / tan_x,
                                       local[:, 2] + np.abs(local[:, 1]) / tan_y)))
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    distance = max(distance, radius * 1e-3 + 1e-3)
    T[:3, 3] = centre + distance * back
    near = max(0.01, 0.5 * (distance - radius))
    far = distance + max(50.0, 10.0 * radius)
    return Camera(T, window, near_m=near, far_m=far)


def orthographic_camera(centre: np.ndarray, view_dir: np.ndarray, up: np.ndarray, height_m: float,
                        aspect: float, *, distance_m: float = 10.0) -> Camera:
    """An orthographic camera centred on a point, ``height_m`` tall in the image."""
    centre = np.asarray(centre, dtype=float)
    eye = centre - distance_m * np.asarray(view_dir, dtype=float) / np.linalg.norm(view_dir)
    half = 0.5 * height_m
    return Camera(look_at(eye, centre, up), np.array([-half * aspect, half * aspect, -half, half]),
                  near_m=0.1, far_m=2 * distance_m, orthographic=True)


def usd_camera_at(data: CameraData, time: float) -> Camera:
    """A camera from ``render_io.CameraData``, interpolated between its sampled times.

    Args:
        data: Samples from ``modan_usd.usd.render_io.read_camera``.
        time: The time code.

    Returns:
        The camera (window not yet conformed to an image).
    """
    times = np.asarray(data.times)
    i, k, a = bracket(times, time)
    T = interpolate_rigid(data.T_world_cam[i], data.T_world_cam[k], a)
    window = (1 - a) * data.window[i] + a * data.window[k]
    near, far = (1 - a) * data.clipping_m[i] + a * data.clipping_m[k]
    return Camera(T, window, near_m=float(near), far_m=float(far),
                  orthographic=data.projection == "orthographic", name=data.path)
