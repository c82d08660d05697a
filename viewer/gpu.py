"""GPU resources for the renderer: skinned batches with palette textures, instanced primitives, lines.

Thin wrappers over moderngl objects; they hold no scene logic. Each
``draw``/``update`` call takes plain numpy arrays.
"""

from __future__ import annotations

import moderngl
import numpy as np

from modan_usd_viewer import primitives
from modan_usd_viewer.scene import MeshBatch


def _mat(M: np.ndarray) -> bytes:
    """Column-major float32 bytes of a 4x4 (what GLSL ``mat4`` uniforms take)."""
    return np.asarray(M, dtype=np.float32).T.tobytes()


def set_uniform(program: moderngl.Program, name: str, value: object) -> None:
    """Set a uniform if the program uses it (4x4 numpy matrices are transposed to column-major)."""
    if name not in program:
        return
    if isinstance(value, np.ndarray) and value.shape == (4, 4):
        program[name].write(_mat(value))
    else:
        program[name].value = value


class BatchGPU:
    """A mesh batch on the GPU with its skinning palette texture."""

    def __init__(self, ctx: moderngl.Context, batch: MeshBatch, n_joints: int,
                 programs: tuple[moderngl.Program, ...]) -> None:
        self.batch = batch
        self.n_joints = n_joints
        self.vertex_count = len(batch.positions)
        self.buffers = [ctx.buffer(a.tobytes()) for a in (batch.positions, batch.normals, batch.joints,
                                                          batch.weights, batch.colors)]
        self.index = ctx.buffer(batch.indices.tobytes())
        self.palette = ctx.texture((3, n_joints + 1), 4, dtype="f4")
        self.palette.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.upload(np.zeros((0, 4, 4)))
        p, n, j, w, c = self.buffers
        content = [(p, "3f", "in_pos"), (n, "3f", "in_nrm"), (j, "4i 4i", "in_j0", "in_j1"),
                   (w, "4f 4f", "in_w0", "in_w1"), (c, "3f", "in_col")]
        self.vaos = {id(prog): ctx.vertex_array(prog, content, index_buffer=self.index, index_element_size=4,
                                                skip_errors=True) for prog in programs}
        self.points_vaos = {id(prog): ctx.vertex_array(prog, content, skip_errors=True) for prog in programs}

    def upload(self, palette: np.ndarray) -> None:
        """Write skinning transforms (J, 4, 4); the row after the last joint is the identity."""
        rows = np.tile(np.eye(4, dtype=np.float32)[:3], (self.n_joints + 1, 1, 1))
        if len(palette):
            rows[: len(palette)] = np.asarray(palette, dtype=np.float32)[:, :3, :]
        self.palette.write(rows.tobytes())

    def draw(self, program: moderngl.Program) -> None:
        """Draw the triangles with a program whose uniforms are set."""
        self.palette.use(0)
        set_uniform(program, "u_palette", 0)
        self.vaos[id(program)].render(moderngl.TRIANGLES)

    def feedback(self, ctx: moderngl.Context, program: moderngl.Program) -> np.ndarray:
        """Run the skinning vertex shader through transform feedback: (V, 3) float32 outputs."""
        out = ctx.buffer(reserve=self.vertex_count * 12)
        self.palette.use(0)
        set_uniform(program, "u_palette", 0)
        self.points_vaos[id(program)].transform(out, mode=moderngl.POINTS, vertices=self.vertex_count)
        data = np.frombuffer(out.read(), dtype=np.float32).reshape(-1, 3).copy()
        out.release()
        return data

    def release(self) -> None:
        """Free the GL objects."""
        for vao in (*self.vaos.values(), *self.points_vaos.values()):
            vao.release()
        for buf in (*self.buffers, self.index):
            buf.release()
        self.palette.release()


class InstancedPrimitive:
    """A unit primitive drawn many times with per-instance transform and colour."""

    def __init__(self, ctx: moderngl.Context, program: moderngl.Program, primitive: primitives.Primitive) -> None:
        self.ctx, self.program = ctx, program
        positions, normals, indices = primitive
        self.vertices = ctx.buffer(np.hstack([positions, normals]).astype(np.float32).tobytes())
        self.index = ctx.buffer(indices.tobytes())
        self.capacity = 0
        self.instances: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None

    def _reserve(self, n: int) -> None:
        if n <= self.capacity:
            return
        self.capacity = max(64, 2 * n)
        for obj in (self.vao, self.instances):
            if obj is not None:
                obj.release()
        self.instances = self.ctx.buffer(reserve=self.capacity * 80)
        self.vao = self.ctx.vertex_array(self.program, [(self.vertices, "3f 3f", "in_pos", "in_nrm"),
                                                        (self.instances, "16f 4f/i", "i_model", "i_color")],
                                         index_buffer=self.index, index_element_size=4)

    def draw(self, models: np.ndarray, colors: np.ndarray) -> None:
        """Draw instances: (N, 4, 4) transforms, (N, 4) linear RGBA."""
        n = len(models)
        if n == 0:
            return
        self._reserve(n)
        cols = np.ascontiguousarray(np.transpose(models, (0, 2, 1)), dtype=np.float32).reshape(n, 16)
        self.instances.write(np.hstack([cols, colors.astype(np.float32)]).tobytes())
        self.vao.render(moderngl.TRIANGLES, instances=n)


class LineSet:
    """Coloured line segments in a growable vertex buffer."""

    def __init__(self, ctx: moderngl.Context, program: moderngl.Program) -> None:
        self.ctx, self.program = ctx, program
        self.capacity = 0
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None

    def draw(self, segments: np.ndarray, colors: np.ndarray) -> None:
        """Draw (N, 2, 3) segments with (N, 4) colours."""
        n = len(segments)
        if n == 0:
            return
        if 2 * n > self.capacity:
            self.capacity = max(256, 4 * n)
            for obj in (self.vao, self.buffer):
                if obj is not None:
                    obj.release()
            self.buffer = self.ctx.buffer(reserve=self.capacity * 28)
            self.vao = self.ctx.vertex_array(self.program, [(self.buffer, "3f 4f", "in_pos", "in_col")])
        data = np.concatenate([segments.reshape(-1, 3), np.repeat(colors, 2, axis=0)], axis=1)
        self.buffer.write(data.astype(np.float32).tobytes())
        self.vao.render(moderngl.LINES, vertices=2 * n)
