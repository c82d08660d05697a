"""Offscreen moderngl renderer: skinned meshes, ground grid, lighting, overlays, motion-blur accumulation.

One frame: the background and ground grid (cached per camera), every mesh
batch skinned on the GPU (linear blend skinning from the scene's palettes),
translucent ghosts, then the overlays over everything (their depth squeezed
to the front, so joints and the centre of mass show through the body).

Two colour paths, chosen per frame:

* linear (for EXR): half-float colour target, read back as ``float16`` (what
  the EXR stores; reading half is 4x cheaper on llvmpipe than float32);
* sRGB (for PNG): the fragment shaders encode sRGB into an 8-bit target.

Motion blur draws each sub-frame into the float target, reads it back and
averages the sub-frames in float32; the sRGB path then encodes the mean.
The projection is flipped vertically so read-back rows come top row first
(no copy on the CPU). Multisampling is optional (``samples``): on Mesa's
llvmpipe 4x MSAA costs about 4x the frame time.

Works without a display: ``moderngl.create_standalone_context(backend='egl')``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import moderngl
import numpy as np

from modan_usd.errors import ModanError
from modan_usd_viewer import primitives, shaders
from modan_usd_viewer.camera import Camera, view_projection
from modan_usd_viewer.gpu import BatchGPU, InstancedPrimitive, LineSet, set_uniform
from modan_usd_viewer.overlays import build_overlays, ghost_times
from modan_usd_viewer.scene import Scene

FLIP_Y = np.diag([1.0, -1.0, 1.0, 1.0])


class RendererUnavailableError(ModanError):
    """No OpenGL 3.3 context could be created (no EGL / Mesa)."""


@dataclass(frozen=True)
class RenderStyle:
    """Looks of a frame (linear colours).

    Attributes:
        background: Clear colour.
        grid: Draw the ground grid.
        grid_color: Grid line colour (RGBA).
        ghost_alpha: Opacity of ghosts.
        ghost_tint: Colour the ghosts are pulled towards (RGBA, alpha = amount).
    """

    background: tuple[float, float, float] = (0.045, 0.05, 0.06)
    grid: bool = True
    grid_color: tuple[float, float, float, float] = (0.35, 0.37, 0.40, 0.8)
    ghost_alpha: float = 0.25
    ghost_tint: tuple[float, float, float, float] = (0.4, 0.6, 1.0, 0.5)


def create_context() -> moderngl.Context:
    """A headless OpenGL 3.3+ context through EGL.

    Raises:
        RendererUnavailableError: With the reason, when EGL or GL 3.3 is missing.
    """
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl raises plain Exception subclasses
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RendererUnavailableError(f"cannot create an offscreen OpenGL 3.3 context with EGL ({reason}); "
                                  "install Mesa's EGL and DRI drivers (e.g. libegl1 libgl1-mesa-dri)") from None


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function of linear values in [0, 1] (values outside are clipped)."""
    x = np.clip(np.asarray(linear, dtype=float), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


_SRGB_LUT = np.round(srgb_encode(np.linspace(0.0, 1.0, 65536)) * 255.0).astype(np.uint8)


def srgb_bytes(linear: np.ndarray) -> np.ndarray:
    """Linear colour to sRGB uint8 through a 16-bit lookup table (exact to the 8-bit step)."""
    index = np.clip(linear, 0.0, 1.0) * np.float32(65535.0) + np.float32(0.5)
    return _SRGB_LUT[index.astype(np.uint16)]


def nice_spacing(size_m: float) -> float:
    """Grid spacing of about a quarter of the character, on a 1-2.5-5 ladder, m."""
    target = max(size_m / 4.0, 1e-6)
    base = 10.0 ** np.floor(np.log10(target))
    return float(min((m * base for m in (1.0, 2.5, 5.0, 10.0)), key=lambda s: abs(np.log(s / target))))


class _Target:
    """A texture framebuffer (plus an optional multisampled one drawn first)."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], dtype: str, samples: int,
                 depth: moderngl.Renderbuffer) -> None:
        self.texture = ctx.texture(size, 4, dtype=dtype)
        self.fbo = ctx.framebuffer([self.texture], depth)
        self.dtype = dtype
        if samples > 1:
            self.draw_fbo = ctx.framebuffer(ctx.renderbuffer(size, 4, samples=samples, dtype=dtype),
                                            ctx.depth_renderbuffer(size, samples=samples))
        else:
            self.draw_fbo = self.fbo
        self.background = ctx.framebuffer([ctx.texture(size, 4, dtype=dtype)])
        self.background_key: tuple | None = None

    def resolve(self, ctx: moderngl.Context) -> None:
        if self.draw_fbo is not self.fbo:
            ctx.copy_framebuffer(self.fbo, self.draw_fbo)


class Renderer:
    """Draws scenes into an offscreen framebuffer of a fixed size.

    Args:
        width: Image width in pixels.
        height: Image height in pixels.
        samples: MSAA samples (1: none).
        ctx: An existing context (the interactive viewer's); default: a new EGL one.
        style: Looks.
    """

    def __init__(self, width: int, height: int, *, samples: int = 1, ctx: moderngl.Context | None = None,
                 style: RenderStyle | None = None) -> None:
        self._owns_ctx = ctx is None
        self.ctx = c = ctx or create_context()
        self.size = (int(width), int(height))
        self.style = style or RenderStyle()
        self.samples = max(1, min(int(samples), c.max_samples))
        depth = c.depth_renderbuffer(self.size)
        self.linear = _Target(c, self.size, "f2", self.samples, depth)
        self.srgb = _Target(c, self.size, "f1", self.samples, depth)
        self.mesh_prog = c.program(vertex_shader=shaders.MESH_VERTEX, fragment_shader=shaders.LIT_FRAGMENT)
        self.feedback_prog = c.program(vertex_shader=shaders.FEEDBACK_VERTEX, varyings=["out_world"])
        self.instance_prog = c.program(vertex_shader=shaders.INSTANCE_VERTEX,
                                       fragment_shader=shaders.INSTANCE_FRAGMENT)
        self.line_prog = c.program(vertex_shader=shaders.LINE_VERTEX, fragment_shader=shaders.LINE_FRAGMENT)
        self.spheres = InstancedPrimitive(c, self.instance_prog, primitives.sphere())
        self.cylinders = InstancedPrimitive(c, self.instance_prog, primitives.cylinder())
        self.cones = InstancedPrimitive(c, self.instance_prog, primitives.cone())
        self.lines = LineSet(c, self.line_prog)
        self.grid_lines = LineSet(c, self.line_prog)
        self._scene: Scene | None = None
        self._batches: list[BatchGPU] = []
        self._grid: tuple[np.ndarray, np.ndarray, float] | None = None
        self._last: tuple[moderngl.Framebuffer, str] | None = None
        self._blurred: np.ndarray | None = None

    @property
    def aspect(self) -> float:
        """Image width over height."""
        return self.size[0] / self.size[1]

    def _prepare(self, scene: Scene) -> None:
        if scene is self._scene:
            return
        for b in self._batches:
            b.release()
        programs = (self.mesh_prog, self.feedback_prog)
        self._batches = [BatchGPU(self.ctx, batch, len(scene.tracks[batch.skeleton].names)
                                  if batch.skeleton >= 0 else 0, programs) for batch in scene.batches]
        h = scene.size_m()
        lo, hi = scene.bounds(np.array([scene.meta.start_time, scene.meta.end_time]))
        centre = 0.5 * (lo + hi)
        centre -= (centre @ scene.up_vector) * scene.up_vector
        half = max(3.0 * h, 0.6 * float(np.linalg.norm(hi - lo)))
        self._grid = (primitives.grid_lines(centre, scene.up_axis, half, nice_spacing(h)), centre, half)
        self._scene = scene
        self.linear.background_key = self.srgb.background_key = None

    def _frame_uniforms(self, camera: Camera, scene: Scene, srgb: bool) -> None:
        R = np.asarray(camera.T_world_cam)[:3, :3]
        key = R @ np.array([-0.45, 0.75, 0.55])
        fill = R @ np.array([0.7, -0.1, 0.45])
        values = {"u_view_proj": FLIP_Y @ view_projection(camera), "u_key_dir": tuple(key / np.linalg.norm(key)),
                  "u_fill_dir": tuple(fill / np.linalg.norm(fill)), "u_up": tuple(scene.up_vector),
                  "u_eye": tuple(camera.eye_m), "u_srgb": srgb}
        for prog in (self.mesh_prog, self.instance_prog, self.line_prog):
            for name, value in values.items():
                set_uniform(prog, name, value)

    def _draw_meshes(self, scene: Scene, time: float, *, alpha: float = 1.0,
                     tint: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        poses = scene.pose_at(time)
        set_uniform(self.mesh_prog, "u_alpha", alpha)
        set_uniform(self.mesh_prog, "u_tint", tint)
        for gpu in self._batches:
            s = gpu.batch.skeleton
            if s >= 0:
                gpu.upload(poses[s].palette)
            set_uniform(self.mesh_prog, "u_model", poses[s].M_world_skel if s >= 0 else np.eye(4))
            gpu.draw(self.mesh_prog)

    def _draw_overlays(self, scene: Scene, time: float) -> None:
        geo = build_overlays(scene, time).arrays()
        if not any(len(v) for v in geo.values()):
            return
        set_uniform(self.instance_prog, "u_on_top", True)
        set_uniform(self.line_prog, "u_on_top", True)
        self.spheres.draw(primitives.sphere_instances(geo["spheres"]), geo["sphere_colors"])
        self.cylinders.draw(primitives.segment_instances(geo["cylinders"]), geo["cylinder_colors"])
        self.cones.draw(primitives.segment_instances(geo["cones"]), geo["cone_colors"])
        set_uniform(self.line_prog, "u_fade_radius", 0.0)
        self.lines.draw(geo["lines"], geo["line_colors"])
        set_uniform(self.line_prog, "u_on_top", False)

    def _background(self, target: _Target, camera: Camera, srgb: bool) -> None:
        """Clear colour and grid (drawn under everything), then a cleared depth buffer.

        The grid costs more than a copy on llvmpipe, so for single-sample
        targets it is drawn once per camera into a cached texture and copied.
        """
        colour = srgb_encode(self.style.background) if srgb else np.asarray(self.style.background)
        fbo = target.draw_fbo
        if not self.style.grid or self._grid is None:
            fbo.use()
            fbo.clear(*colour, 1.0, depth=1.0)
            return
        key = (id(self._scene), camera.T_world_cam.tobytes(), np.asarray(camera.window).tobytes(), camera.near_m,
               camera.far_m, camera.orthographic)
        cached = fbo is target.fbo
        if cached and target.background_key == key:
            self.ctx.copy_framebuffer(fbo, target.background)
        else:
            dest = target.background if cached else fbo
            dest.use()
            dest.clear(*colour, 1.0, depth=1.0)
            self.ctx.disable(moderngl.DEPTH_TEST)
            self.ctx.enable(moderngl.BLEND)
            self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            segs, centre, half = self._grid
            set_uniform(self.line_prog, "u_fade_centre", tuple(centre))
            set_uniform(self.line_prog, "u_fade_radius", half)
            self.grid_lines.draw(segs, np.tile(self.style.grid_color, (len(segs), 1)))
            self.ctx.disable(moderngl.BLEND)
            if cached:
                target.background_key = key
                self.ctx.copy_framebuffer(fbo, target.background)
        fbo.color_mask = (False, False, False, False)
        fbo.use()
        fbo.clear(depth=1.0)
        fbo.color_mask = (True, True, True, True)
        fbo.use()  # moderngl applies the colour mask when the framebuffer is bound

    def draw(self, scene: Scene, camera: Camera, time: float, *, srgb: bool = False) -> None:
        """Render one instant into the linear (float) or sRGB (8-bit) target."""
        self._prepare(scene)
        camera = camera.conformed(self.aspect)
        ctx, target = self.ctx, self.srgb if srgb else self.linear
        fbo = target.draw_fbo
        ctx.front_face = "cw"  # the vertical flip of FLIP_Y reverses the winding
        self._frame_uniforms(camera, scene, srgb)
        self._background(target, camera, srgb)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.depth_mask = True
        self._draw_meshes(scene, time)
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        for t in ghost_times(scene, time):  # depth first, then colour: one translucent layer per ghost
            fbo.color_mask = (False, False, False, False)
            fbo.use()  # moderngl applies the colour mask when the framebuffer is bound
            self._draw_meshes(scene, t)
            fbo.color_mask = (True, True, True, True)
            fbo.use()
            ctx.depth_func = "<="
            self._draw_meshes(scene, t, alpha=self.style.ghost_alpha, tint=self.style.ghost_tint)
            ctx.depth_func = "<"
        self._draw_overlays(scene, time)
        ctx.disable(moderngl.BLEND)
        ctx.front_face = "ccw"
        target.resolve(ctx)
        self._last = (target.fbo, target.dtype)

    def render(self, scene: Scene, camera: Camera | Sequence[Camera], times: float | np.ndarray, *,
               srgb: bool = False) -> None:
        """Render a frame: one time, or the mean of several (motion blur) accumulated in float32.

        Sub-frames are summed on the CPU: on llvmpipe reading a half-float
        frame back and adding it (a few ms at 1280x720) beats a full-screen
        blending pass (8-15 ms).

        Args:
            scene: What to draw.
            camera: The camera (its window is conformed to the image), or one per time.
            times: One time code, or the sub-frame times to average.
            srgb: Produce sRGB 8-bit (for PNG) instead of linear half float (for EXR).
        """
        times = np.atleast_1d(np.asarray(times, dtype=float))
        cameras = list(camera) if isinstance(camera, list | tuple) else [camera] * len(times)
        if len(cameras) != len(times):
            raise ValueError(f"{len(cameras)} cameras for {len(times)} times")
        if len(times) == 1:
            self.draw(scene, cameras[0], float(times[0]), srgb=srgb)
            self._blurred = None
            return
        w, h = self.size
        total = np.zeros((h, w, 3), dtype=np.float32)
        for t, cam in zip(times, cameras, strict=True):
            self.draw(scene, cam, float(t))
            total += np.frombuffer(self.linear.fbo.read(components=3, dtype="f2"), dtype=np.float16).reshape(h, w, 3)
        total *= np.float32(1.0 / len(times))
        self._blurred = srgb_bytes(total) if srgb else total.astype(np.float16)

    def read(self) -> np.ndarray:
        """The last rendered frame, top row first.

        Returns:
            (height, width, 3) float16 linear colour, or uint8 sRGB after an sRGB render.
        """
        if self._blurred is not None:
            return self._blurred
        if self._last is None:
            raise RuntimeError("nothing rendered yet")
        fbo, dtype = self._last
        w, h = self.size
        data = fbo.read(components=3, dtype=dtype)
        return np.frombuffer(data, dtype=np.uint8 if dtype == "f1" else np.float16).reshape(h, w, 3)

    def image(self, scene: Scene, camera: Camera | Sequence[Camera], times: float | np.ndarray, *,
              srgb: bool = False) -> np.ndarray:
        """:meth:`render` then :meth:`read`."""
        self.render(scene, camera, times, srgb=srgb)
        return self.read()

    def skin_on_gpu(self, scene: Scene, time: float) -> list[np.ndarray]:
        """World positions (m) of every batch's vertices as the vertex shader computes them (for tests)."""
        self._prepare(scene)
        self.linear.fbo.use()  # a complete framebuffer must be bound, even with the rasterizer off
        poses = scene.pose_at(time)
        out = []
        for gpu in self._batches:
            s = gpu.batch.skeleton
            if s >= 0:
                gpu.upload(poses[s].palette)
            set_uniform(self.feedback_prog, "u_model", poses[s].M_world_skel if s >= 0 else np.eye(4))
            out.append(gpu.feedback(self.ctx, self.feedback_prog))
        return out

    def release(self) -> None:
        """Free the scene's GPU objects, and the context when this renderer created it."""
        for b in self._batches:
            b.release()
        self._batches, self._scene = [], None
        if self._owns_ctx:
            self.ctx.release()
