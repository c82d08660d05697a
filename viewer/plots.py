"""Plots of the selected link over time (ImPlot): joint angles, and torques and contact forces when present.

:func:`link_series` builds the curves without a window: the joint's limit
coordinates (a spherical joint's rotation-vector components, a revolute
joint's angle, the root's orientation; degrees, the same coordinates the
limits use) from the shown motion (base plus recorded spans), and, when the
stage holds ``modan optimize`` results (``modan:jointTorques``,
``modan:contactForces``, ``modan:rootResidual*``), the link's torques (N m),
the force magnitude of each contact point on the link (N) and, for the root,
the magnitudes of the residual ("ghost") force and torque. :func:`plot_panel` draws them with the
current frame marked; dragging the marker scrubs the time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from modan_usd_viewer.app import App

AXES = ("x", "y", "z")


@dataclass
class Series:
    """Curves sharing one time axis.

    Attributes:
        title: Plot title.
        unit: Y unit.
        times: (T,) time codes.
        labels: One per curve.
        values: (T, len(labels)).
    """

    title: str
    unit: str
    times: np.ndarray
    labels: list[str]
    values: np.ndarray


@dataclass
class LinkPlots:
    """Every plot of one link."""

    link: str
    series: list[Series] = field(default_factory=list)


def _rotvec_deg(quat_xyzw: np.ndarray) -> np.ndarray:
    from modan_usd.solvers.motion.rotations import quat_to_rotvec

    return np.degrees(quat_to_rotvec(quat_xyzw))


def joint_angles(kin: Any, link_index: int, Q: np.ndarray) -> tuple[list[str], np.ndarray]:
    """The link joint's limit coordinates over a motion, degrees: ``(labels, (F, k))`` (k = 0 for fixed)."""
    link = kin.character.links[link_index]
    iq = int(kin.idx_q[link_index])
    Q = np.atleast_2d(Q)
    if iq < 0 or link.joint_type == "fixed":
        return [], np.zeros((len(Q), 0))
    if link.joint_type == "free":
        return [f"root rot {a}" for a in AXES], _rotvec_deg(Q[:, iq + 3:iq + 7])
    if link.joint_type == "spherical":
        return [f"rot {a}" for a in AXES], _rotvec_deg(Q[:, iq:iq + 4])
    return ["angle"], np.degrees(Q[:, iq:iq + 1])


def link_series(kin: Any, link: str, frames: np.ndarray, Q: np.ndarray,
                results: dict[str, Any] | None = None) -> LinkPlots:
    """The curves of one link: joint angles from ``Q`` at ``frames``, torques and contact forces from ``results``.

    Args:
        kin: The kinematic model.
        link: Link name.
        frames: (F,) time codes of ``Q``.
        Q: (F, nq) the shown motion.
        results: ``read_result_samples`` output (None: angles only).
    """
    names = [lk.name for lk in kin.character.links]
    index = names.index(link)
    plots = LinkPlots(link)
    labels, angles = joint_angles(kin, index, Q)
    if labels:
        plots.series.append(Series("joint angles", "deg", np.asarray(frames, dtype=float), labels, angles))
    results = results or {}
    torques = results.get("joint_torques")
    iv, nv = int(kin.idx_v[index]), kin.character.links[index].dof
    if torques is not None and iv >= 0 and nv and kin.character.links[index].joint_type != "free":
        times, tau = torques
        if tau.shape[1] >= iv + nv:
            tlabels = ["torque"] if nv == 1 else [f"torque {a}" for a in AXES[:nv]]
            plots.series.append(Series("joint torques", "N m", times, tlabels, tau[:, iv:iv + nv]))
    forces = results.get("contact_forces")
    point_names = results.get("contact_point_names") or []
    if forces is not None and point_names:
        times, F = forces
        mine = [i for i, n in enumerate(point_names) if n.split(".", 1)[0] == link and i < F.shape[1]]
        if mine:
            plots.series.append(Series("contact forces", "N", times, [point_names[i].split(".", 1)[-1] for i in mine],
                                       np.linalg.norm(F[:, mine], axis=-1)))
    residual_f, residual_t = results.get("root_residual_force"), results.get("root_residual_torque")
    if kin.character.links[index].parent < 0 and residual_f is not None and residual_t is not None:
        times, Fr = residual_f
        _, Tr = residual_t
        if len(Tr) == len(Fr):
            plots.series.append(Series("root residual", "N, N m", times, ["|force| (N)", "|torque| (N m)"],
                                       np.stack([np.linalg.norm(Fr, axis=1), np.linalg.norm(Tr, axis=1)], axis=1)))
    return plots


def current_plots(app: App, link: str) -> LinkPlots:
    """The selected link's plots, cached until the motion, the layer or the selection changes."""
    if app.plot_cache is not None and app.plot_cache.link == link:
        return app.plot_cache
    from modan_usd.usd.attribute_edit import read_result_samples

    frames, Q = app.doc.recording.merged()
    try:
        results = read_result_samples(app.doc.edit_stage)
    except Exception:  # plots are a view: a stage without results still shows the angles
        results = None
    app.plot_cache = link_series(app.doc.kin, link, frames, Q, results)
    return app.plot_cache


def plot_panel(app: App) -> None:
    """ImPlot curves of the selected link, the current frame marked (drag the marker to scrub)."""
    from imgui_bundle import imgui, implot

    name = app.state.selection
    if app.doc.kin is None or name is None:
        imgui.text_disabled("select a link to plot its joint")
        return
    plots = current_plots(app, name)
    if not plots.series:
        imgui.text_disabled(f"{name}: a fixed joint has nothing to plot")
        return
    marker = imgui.ImVec4(1.0, 0.85, 0.2, 1.0)
    for k, series in enumerate(plots.series):
        if implot.begin_plot(f"{series.title} ({series.unit})##{name}{k}", imgui.ImVec2(-1, 150)):
            implot.setup_axes("time code", series.unit, implot.AxisFlags_.auto_fit, implot.AxisFlags_.auto_fit)
            xs = np.ascontiguousarray(series.times, dtype=float)
            for i, label in enumerate(series.labels):
                implot.plot_line(label, xs, np.ascontiguousarray(series.values[:, i], dtype=float))
            changed, t, *_ = implot.drag_line_x(k, float(app.state.time), marker, 1.5)
            if changed:
                app.state.time = float(np.clip(t, app.state.start, app.state.end))
                app.state.playing = False
            implot.end_plot()
