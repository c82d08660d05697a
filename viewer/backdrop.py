"""The viewport image as the window's backdrop: one framebuffer blit instead of an ImGui image quad.

Showing the renderer's 920x640 texture with ``imgui.image`` costs about
10 ms per frame on Mesa's llvmpipe (a blended, textured quad through
ImGui's shader). Instead the ImGui windows are made see-through
(``WindowBg`` alpha 0, so the panels look the same over a cleared
backdrop), the viewport keeps its place with an ``imgui.dummy`` of the same
size. hello_imgui's ``custom_background`` callback (run before the frame's
widgets) clears the window to the panels' colour (:func:`clear`); the
viewport panel, right after rendering the frame, copies the renderer's
framebuffer into the viewport's rectangle of the window with
``glBlitFramebuffer`` (:func:`blit`, flipped vertically: the renderer's rows
are top row first), so the image is this frame's; ImGui then draws the
markers, the gizmo and the panels over it.
"""

from __future__ import annotations

from typing import Any

from imgui_bundle import imgui

_window_bg: tuple[float, float, float] = (0.06, 0.06, 0.06)


def make_windows_see_through() -> None:
    """Remember the style's window colour (premultiplied by its alpha) and make window backgrounds clear.

    hello_imgui clears to black before ImGui draws a window's (translucent) background, so clearing to
    the premultiplied colour keeps the panels' look.
    """
    global _window_bg
    style = imgui.get_style()
    c = style.color_(imgui.Col_.window_bg)
    _window_bg = (c.x * c.w, c.y * c.w, c.z * c.w)
    style.set_color_(imgui.Col_.window_bg, imgui.ImVec4(c.x, c.y, c.z, 0.0))


def _drain_errors(GL: Any) -> None:
    """Drop GL errors left by earlier calls (a moderngl read can leave one), which PyOpenGL would raise here."""
    for _ in range(8):
        if GL.glGetError() == GL.GL_NO_ERROR:
            return


def _framebuffer_size() -> tuple[float, float, int, int]:
    io = imgui.get_io()
    sx, sy = io.display_framebuffer_scale.x, io.display_framebuffer_scale.y
    return sx, sy, int(io.display_size.x * sx), int(io.display_size.y * sy)


def clear() -> None:
    """Clear the window's framebuffer to the panels' colour (hello_imgui's ``custom_background``)."""
    from OpenGL import GL

    _drain_errors(GL)
    _, _, fb_w, fb_h = _framebuffer_size()
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
    GL.glDisable(GL.GL_SCISSOR_TEST)
    GL.glViewport(0, 0, fb_w, fb_h)
    GL.glClearColor(*_window_bg, 1.0)
    GL.glClear(GL.GL_COLOR_BUFFER_BIT)


def blit(fbo: Any, rect: tuple[float, float, float, float]) -> None:
    """Copy ``fbo`` (a moderngl framebuffer, top row first) into ``rect`` of the window's framebuffer.

    Args:
        fbo: The renderer's single-sample colour framebuffer.
        rect: ``(x, y, width, height)`` of the viewport in window points (top-left origin).
    """
    from OpenGL import GL

    _drain_errors(GL)
    sx, sy, _, fb_h = _framebuffer_size()
    x, y, w, h = rect
    src_w, src_h = fbo.size
    x0, top = int(round(x * sx)), fb_h - int(round(y * sy))
    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, fbo.glo)
    GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, 0)
    GL.glBlitFramebuffer(
        0,
        0,
        src_w,
        src_h,
        x0,
        top,
        x0 + int(round(w * sx)),
        top - int(round(h * sy)),
        GL.GL_COLOR_BUFFER_BIT,
        GL.GL_NEAREST,
    )
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
