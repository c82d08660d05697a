"""The 3-D viewport inside the window: the renderer's image, an id buffer for picking, a live pose.

The :class:`~modan_usd_viewer.renderer.Renderer` draws into its own sRGB
texture in the window's GL context; ImGui shows that texture (the
renderer's projection is already flipped, so row 0 is the top and the image
needs no flip). A second pass draws the dominant joint id of each skinned
vertex into an integer texture: a full-screen background pass writes id 0
first (``fbo.clear`` leaves integer attachments undefined).
:class:`EditableScene` shows a pose given as a configuration ``q`` (the
pose being dragged) instead of the stage's, without touching USD.
"""

from __future__ import annotations

from typing import Any

import moderngl
import numpy as np

from modan_usd_viewer import picking, shaders
from modan_usd_viewer.camera import Camera, view_projection
from modan_usd_viewer.gpu import BatchGPU, set_uniform
from modan_usd_viewer.pose import compose_trs, forward_kinematics, rigid_part
from modan_usd_viewer.renderer import FLIP_Y, Renderer, RenderStyle
from modan_usd_viewer.scene import Scene, SkeletonPose

ID_VERTEX = "#version 330\n" + shaders.SKINNING + """
uniform mat4 u_view_proj;
uniform mat4 u_model;
in uint in_id;
flat out uint v_id;

void main() {
    mat4 m = skin_matrix();
    v_id = in_id;
    gl_Position = u_view_proj * (u_model * vec4((m * vec4(in_pos, 1.0)).xyz, 1.0));
}
"""

ID_FRAGMENT = """#version 330
flat in uint v_id;
out uint f_id;
void main() { f_id = v_id; }
"""

BACKGROUND_VERTEX = """#version 330
void main() {
    vec2 p = vec2(float((gl_VertexID & 1) * 4 - 1), float((gl_VertexID & 2) * 2 - 1));
    gl_Position = vec4(p, 1.0, 1.0);
}
"""

BACKGROUND_FRAGMENT = """#version 330
out uint f_id;
void main() { f_id = 0u; }
"""


class EditableScene(Scene):
    """A :class:`Scene` that can show one skeleton in a pose given as a configuration.

    Attributes:
        live: ``(skeleton, (J, 4, 4) joint-local transforms)`` shown at every time, or None.
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        self._live: tuple[int, np.ndarray] | None = None
        self._live_pose: SkeletonPose | None = None

    @property
    def live(self) -> tuple[int, np.ndarray] | None:
        """The skeleton shown in a given pose, and its joint-local transforms."""
        return self._live

    @live.setter
    def live(self, value: tuple[int, np.ndarray] | None) -> None:
        self._live, self._live_pose = value, None
        if value is not None:  # forward kinematics once per change, not once per pose_at call
            s, T_local = value
            p, track = self.tracks[s].poses, self.tracks[s]
            K = forward_kinematics(p.parents, T_local)
            palette = K @ track.T_bind_inv if p.has_bind_pose else K
            self._live_pose = SkeletonPose(palette, p.M_world_skel, rigid_part(p.M_world_skel @ K))

    def pose_at(self, time: float) -> tuple[SkeletonPose, ...]:
        """The stage's poses, with the live skeleton (if any) replaced."""
        poses = super().pose_at(time)
        if self._live is None or self._live_pose is None:
            return poses
        out = list(poses)
        out[self._live[0]] = self._live_pose
        return tuple(out)


def skeleton_of(scene: Scene, joint_paths: tuple[str, ...]) -> tuple[int, np.ndarray]:
    """The skeleton track holding a character's joints, and each link's joint index in it.

    Raises:
        LookupError: When no skeleton has every joint.
    """
    for s, track in enumerate(scene.tracks):
        joints = list(track.poses.joints)
        if all(j in joints for j in joint_paths):
            return s, np.array([joints.index(j) for j in joint_paths], dtype=int)
    raise LookupError("no skeleton of the scene holds the character's joints")


def local_transforms_of_q(kin: Any, scene: Scene, skeleton: int, link_joint: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(J, 4, 4) joint-local transforms (skeleton units) of a configuration, for :attr:`EditableScene.live`."""
    from modan_usd.character.pose import q_to_local

    track = scene.tracks[skeleton]
    trans, quat = q_to_local(kin, q)
    t, r, sc = track.t_local[0].copy(), track.q_local[0].copy(), track.s_local[0].copy()
    t[link_joint], r[link_joint] = trans[0], quat[0]
    return compose_trs(t, r, sc)


class Viewport:
    """Renderer plus id buffer of one size in the window's GL context.

    Args:
        ctx: The window's moderngl context.
        width: Image width, px.
        height: Image height, px.
    """

    def __init__(self, ctx: moderngl.Context, width: int, height: int) -> None:
        self.ctx = ctx
        self.id_prog = ctx.program(vertex_shader=ID_VERTEX, fragment_shader=ID_FRAGMENT)
        self.bg_prog = ctx.program(vertex_shader=BACKGROUND_VERTEX, fragment_shader=BACKGROUND_FRAGMENT)
        self.bg_vao = ctx.vertex_array(self.bg_prog, [])
        self.renderer: Renderer | None = None
        self.size = (0, 0)
        self._scene: Scene | None = None
        self._id_batches: list[tuple[BatchGPU, moderngl.VertexArray, moderngl.Buffer]] = []
        self.resize(width, height)

    def resize(self, width: int, height: int) -> None:
        """Make targets of a new size (nothing happens when the size is unchanged)."""
        size = (max(8, int(width)), max(8, int(height)))
        if size == self.size:
            return
        if self.renderer is not None:
            self.renderer.release()
        self.renderer = Renderer(*size, ctx=self.ctx, style=RenderStyle())
        self.size = size
        self.ids = self.ctx.texture(size, 1, dtype="u4")
        self.ids.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.id_fbo = self.ctx.framebuffer([self.ids], self.ctx.depth_renderbuffer(size))

    @property
    def texture(self) -> moderngl.Texture:
        """The sRGB colour texture of the last :meth:`draw`."""
        assert self.renderer is not None
        return self.renderer.srgb.texture

    def _prepare_ids(self, scene: Scene) -> None:
        if scene is self._scene:
            return
        for gpu, vao, buf in self._id_batches:
            vao.release()
            buf.release()
            gpu.release()
        self._id_batches = []
        for batch in scene.batches:
            n_joints = len(scene.tracks[batch.skeleton].names) if batch.skeleton >= 0 else 0
            gpu = BatchGPU(self.ctx, batch, n_joints, ())
            ids = picking.vertex_ids(batch.skeleton, batch.joints, batch.weights, n_joints)
            buf = self.ctx.buffer(ids.tobytes())
            p, _, j, w, _ = gpu.buffers
            vao = self.ctx.vertex_array(self.id_prog, [(p, "3f", "in_pos"), (j, "4i 4i", "in_j0", "in_j1"),
                                                       (w, "4f 4f", "in_w0", "in_w1"), (buf, "1u", "in_id")],
                                        index_buffer=gpu.index, index_element_size=4, skip_errors=True)
            self._id_batches.append((gpu, vao, buf))
        self._scene = scene

    def draw(self, scene: Scene, camera: Camera, time: float, *, ids: bool = True) -> None:
        """Render the colour image of an instant (and its id buffer; with ``ids=False`` only on demand)."""
        assert self.renderer is not None
        self.renderer.draw(scene, camera, time, srgb=True)
        self._last_view: tuple[Scene, Camera, float] | None = (scene, camera, time)
        self._ids_fresh = False
        if ids:
            self.draw_ids(scene, camera, time)

    def ensure_ids(self) -> None:
        """Draw the id buffer of the last :meth:`draw` unless it is drawn already (picking needs it).

        The id pass costs about as much as the colour pass on llvmpipe, so the viewer draws it only
        while the mouse is over the viewport (and for scripted ``mouse_to_link``).
        """
        view = getattr(self, "_last_view", None)
        if view is not None and not getattr(self, "_ids_fresh", False):
            self.draw_ids(*view)

    def draw_ids(self, scene: Scene, camera: Camera, time: float) -> None:
        """Draw dominant-joint ids into the integer target (background 0)."""
        assert self.renderer is not None
        self._prepare_ids(scene)
        ctx = self.ctx
        camera = camera.conformed(self.renderer.aspect)
        self.id_fbo.use()
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_mask = True
        ctx.depth_func = "1"  # always: the background pass writes id 0 and depth 1 everywhere
        self.bg_vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.depth_func = "<"
        set_uniform(self.id_prog, "u_view_proj", FLIP_Y @ view_projection(camera))
        poses = scene.pose_at(time)
        for gpu, vao, _ in self._id_batches:
            s = gpu.batch.skeleton
            if s >= 0:
                gpu.upload(poses[s].palette)
            set_uniform(self.id_prog, "u_model", poses[s].M_world_skel if s >= 0 else np.eye(4))
            gpu.palette.use(0)
            set_uniform(self.id_prog, "u_palette", 0)
            vao.render(moderngl.TRIANGLES)
        self._ids_fresh = True

    def read_ids(self, x: float, y: float, radius: int = 3) -> np.ndarray:
        """The (2r+1, 2r+1) id window around pixel ``(x, y)`` (top row first; outside: 0)."""
        w, h = self.size
        cx, cy = int(np.floor(x)), int(np.floor(y))
        x0, y0 = max(0, cx - radius), max(0, cy - radius)
        x1, y1 = min(w, cx + radius + 1), min(h, cy + radius + 1)
        out = np.zeros((2 * radius + 1, 2 * radius + 1), dtype=np.uint32)
        if x1 <= x0 or y1 <= y0:
            return out
        data = self.id_fbo.read(viewport=(x0, y0, x1 - x0, y1 - y0), components=1, dtype="u4")
        block = np.frombuffer(data, dtype=np.uint32).reshape(y1 - y0, x1 - x0)
        out[y0 - (cy - radius):y1 - (cy - radius), x0 - (cx - radius):x1 - (cx - radius)] = block
        return out

    def pick(self, x: float, y: float, radius: int = 3) -> int:
        """The id under pixel ``(x, y)`` of the last id pass (nearest within ``radius``), 0 for none."""
        return picking.pick(self.read_ids(x, y, radius), radius + 0.5, radius + 0.5, radius=radius)

    def release(self) -> None:
        """Free the GL objects (the context stays)."""
        if self.renderer is not None:
            self.renderer.release()
        self._scene = None
