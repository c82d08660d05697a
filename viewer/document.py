"""The stage under edit, without a window: edit layer, character, kinematic model, base motion, saving.

:class:`Document` is the stage being edited: the edit (recording) layer
composed over the input, the character, its kinematic model and the base
motion sampled at every frame, with the recorded spans
(:class:`~modan_usd_viewer.recording.RecordingSession`). It touches USD
only through ``modan_usd.usd`` functions.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from modan_usd.errors import InputError, ModanError
from modan_usd_viewer.recording import RecordingSession, nearest_frame_index


def default_layer_path(stage_path: str | os.PathLike[str]) -> Path:
    """``<stage>_recording.usda`` beside the stage."""
    p = Path(stage_path)
    return p.with_name(f"{p.stem}_recording.usda")


class Document:
    """The stage under edit: edit layer, character, kinematic model, base motion and recording.

    Args:
        stage_path: The input stage (never written).
        layer_path: The edit/recording layer (created in memory when missing).

    Attributes:
        edit_stage: Stage on the edit layer (edit target) composing the input.
        character: The character, or None when the stage has none (``problem`` says why).
        kin: Its kinematic model (None without a character).
        frames: (F,) every whole time code of the range; the base motion is sampled there.
        base_Q: (F, nq) the base motion (the stage as opened, edit layer included) at ``frames``.
        recording: The recorded spans over the base motion.
        dirty: Unsaved edits exist.
    """

    def __init__(self, stage_path: str | os.PathLike[str], layer_path: str | os.PathLike[str] | None = None) -> None:
        from modan_usd.usd.stage_io import open_edit_stage
        from modan_usd_viewer.layer_access import write_problem

        self.stage_path = Path(stage_path)
        self.layer_path = Path(layer_path) if layer_path else default_layer_path(stage_path)
        self.edit_stage = open_edit_stage(self.stage_path, self.layer_path, require_writable=False)
        self.read_only: str | None = write_problem(self.layer_path)  # why Save needs another path (None: it does not)
        self._read_stage()
        self.dirty = False

    def _read_stage(self) -> None:
        """Read what is drawn and edited from the edit stage: render data, range, character, model, base motion."""
        from modan_usd.character.pinocchio_model import build_model
        from modan_usd.usd.character_reader import read_character
        from modan_usd.usd.motion_io import read_motion
        from modan_usd.usd.render_io import read_render_data

        self.problem = ""
        try:
            self.render_data = read_render_data(self.edit_stage)
            meta = self.render_data.meta
        except ModanError as exc:  # nothing to draw: the window still opens and says so
            from modan_usd.usd.render_io import read_stage_meta

            self.render_data, meta = None, read_stage_meta(self.edit_stage)
            self.problem = f"{self.stage_path.name} has nothing to draw ({str(exc).split(': ', 1)[-1]})"
        self.start, self.end = float(meta.start_time), float(max(meta.end_time, meta.start_time))
        self.fps = float(getattr(meta, "time_codes_per_second", 24.0) or 24.0)
        self.frames = np.arange(math.ceil(self.start), math.floor(self.end) + 1, dtype=float)
        if self.frames.size == 0:
            self.frames = np.array([self.start])
        self.character: Any = None
        self.kin: Any = None
        self.base_Q = np.zeros((len(self.frames), 0))
        try:
            if self.render_data is None:
                raise ModanError("no meshes")
            self.character = read_character(self.edit_stage)
            self.kin = build_model(self.character)
            _, self.base_Q = read_motion(self.edit_stage, self.kin, self.frames)
        except ModanError as exc:
            self.character, self.kin = None, None
            self.problem = self.problem or f"no editable character: {exc}"
        self.recording = RecordingSession(self.frames, self.base_Q)
        self.attribute_version = getattr(self, "attribute_version", -1) + 1
        self._sources_key: tuple[str, int] | None = None
        self._sources: dict[str, dict[str, Any]] = {}

    @property
    def link_names(self) -> tuple[str, ...]:
        """Link names in character order (empty without a character)."""
        return tuple(link.name for link in self.character.links) if self.character is not None else ()

    def link(self, name: str) -> Any:
        """The character's link called ``name``."""
        return self.character.links[self.link_names.index(name)]

    def frame_index(self, time: float) -> int:
        """Index in ``frames`` of the whole frame nearest ``time``."""
        return nearest_frame_index(self.frames, time)

    def base_q(self, time: float) -> np.ndarray:
        """The base motion's pose at the frame nearest ``time``."""
        return self.base_Q[self.frame_index(time)].copy()

    def current_q(self, time: float) -> np.ndarray:
        """The pose shown at the frame nearest ``time``: base motion with recorded spans on top."""
        return self.recording.q_at(self.frames[self.frame_index(time)])

    def link_positions(self, q: np.ndarray) -> np.ndarray:
        """(n_links, 3) world joint positions of a pose, m."""
        from modan_usd.character.pinocchio_model import link_placements

        return link_placements(self.kin, q)[:, :3, 3]

    def write_times(self, times: np.ndarray) -> None:
        """Author the current poses at ``times`` into the edit layer (other samples kept)."""
        from modan_usd.usd.pose_io import write_poses

        times = np.asarray(times, dtype=float)
        if times.size == 0:
            return
        Q = np.stack([self.recording.q_at(t) for t in times])
        write_poses(self.edit_stage, self.kin, times, Q)
        self.dirty = True

    # ------------------------------------------------------------------ pins

    def posing_pins(self) -> list[Any]:
        """The stage's posing pins (``ModanPin`` prims of kind ``pin``); empty without a character or readable pins."""
        from modan_usd.usd.pin_edit import posing_pins

        if self.kin is None:
            return []
        try:
            return posing_pins(self.edit_stage)
        except ModanError:
            return []

    def set_pin_priority(self, pin_name: str, level: object, importance: object) -> tuple[int, float]:
        """Author a stage pin's level and importance into the edit layer.

        Raises:
            InputError: A bad value or an unknown pin (nothing written).
        """
        from modan_usd.usd.pin_edit import set_pin_priority

        out = set_pin_priority(self.edit_stage, pin_name, level, importance)
        self.dirty = True
        return out

    def add_stage_pin(self, link: str, level: object, importance: object) -> Any:
        """Write a posing pin on ``link`` (every time, no target) into the edit layer; returns the stored pin.

        Raises:
            ModanError: No character, a bad value or an unknown link (nothing written).
        """
        from modan_usd.usd.pin_edit import add_posing_pin

        if self.kin is None:
            raise ModanError("the stage has no character to pin")
        pin = add_posing_pin(self.edit_stage, self.kin.character, link, level, importance)
        self.dirty = True
        return pin

    # ------------------------------------------------------------------ link attributes

    def attribute_sources(self, link: str) -> dict[str, dict[str, Any]]:
        """Each editable attribute of a link: composed value, source layer and kind (cached per edit)."""
        from modan_usd.usd.attribute_edit import attribute_sources

        key = (link, self.attribute_version)
        if self._sources_key != key:
            sources = attribute_sources(self.edit_stage, link)
            for info in sources.values():  # a new layer lives in memory under a temporary name until saved
                if info["kind"] == "override":
                    info["layer"] = str(self.layer_path)
            self._sources, self._sources_key = sources, key
        return self._sources

    def set_attribute(self, link: str, attr: str, value: Any) -> None:
        """Author a link attribute into the edit layer (validated) and re-read the character.

        Raises:
            InputError: A bad value (nothing is written).
        """
        from modan_usd.usd.attribute_edit import set_link_attribute

        set_link_attribute(self.edit_stage, link, attr, value)
        self._attributes_changed()

    def revert_attribute(self, link: str, attr: str) -> bool:
        """Clear the edit layer's opinion of a link attribute (the preset's or character's shows again)."""
        from modan_usd.usd.attribute_edit import revert_link_attribute

        cleared = revert_link_attribute(self.edit_stage, link, attr)
        if cleared:
            self._attributes_changed()
        return cleared

    def _attributes_changed(self) -> None:
        """Re-read the character and its model so posing and the solvers use the new values."""
        from modan_usd.character.pinocchio_model import build_model
        from modan_usd.usd.character_reader import read_character

        self.character = read_character(self.edit_stage)
        self.kin = build_model(self.character)
        self.attribute_version += 1
        self.dirty = True

    # ------------------------------------------------------------------ keys and motion

    def key_times(self) -> np.ndarray:
        """The motion's key times (``modan:keyTimes``; empty when none)."""
        from modan_usd.usd.annotations_io import read_key_times
        from modan_usd.usd.motion_io import animation_of

        if self.character is None:
            return np.zeros(0)
        return read_key_times(animation_of(self.edit_stage))

    def add_key(self, time: float) -> float:
        """Write the shown pose at the frame nearest ``time`` as a key (``write_poses(key=True)``).

        Pending recorded spans are kept first (the key's write rewrites the motion in the layer).

        Returns:
            The key's time code.
        """
        from modan_usd.usd.pose_io import write_poses
        from modan_usd_viewer import span_layers

        t = self.recording.snap(time)
        q = self.current_q(t)
        span_layers.keep(self)
        write_poses(self.edit_stage, self.kin, np.array([t]), q[None], key=True)
        self.dirty = True
        return t

    def delete_key(self, time: float) -> float | None:
        """Unmark the key at the frame nearest ``time`` (its pose stays as a plain sample).

        Returns:
            The removed key's time code, or None when that frame is no key.
        """
        from modan_usd.usd.annotations_io import write_key_times
        from modan_usd.usd.motion_io import animation_of

        t = self.recording.snap(time)
        keys = self.key_times()
        hit = np.isclose(keys, t, atol=1e-6)
        if not hit.any():
            return None
        write_key_times(animation_of(self.edit_stage), keys[~hit])
        self.dirty = True
        return t

    def move_key(self, from_time: float, to_time: float) -> tuple[float, float]:
        """Move the key at the frame nearest ``from_time`` to the frame nearest ``to_time`` (sample and mark).

        The recorded spans must be kept first (the motion is rewritten in the layer); the base motion is read
        again afterwards.

        Returns:
            ``(from, to)`` time codes.

        Raises:
            InputError: No key there, or the target is a key already.
        """
        from modan_usd.usd.key_edit import move_key
        from modan_usd_viewer import span_layers

        span_layers.keep(self)
        t0, t1 = self.recording.snap(from_time), self.recording.snap(to_time)
        move_key(self.edit_stage, self.kin, t0, t1)
        self.reload_motion()
        self.dirty = True
        return t0, t1

    def reload_motion(self) -> None:
        """Read the base motion again from the edit stage (after a solver wrote it); recorded spans restart.

        Pending spans are kept first (merged into the layer), so their layers no longer hide it.
        """
        from modan_usd.usd.motion_io import read_motion
        from modan_usd_viewer import span_layers

        span_layers.keep(self)

        _, self.base_Q = read_motion(self.edit_stage, self.kin, self.frames)
        self.recording = RecordingSession(self.frames, self.base_Q)

    def reread_render_data(self) -> Any:
        """The edit stage's render data again (after writing poses)."""
        from modan_usd.usd.render_io import read_render_data

        self.render_data = read_render_data(self.edit_stage)
        return self.render_data

    def autosave_path(self) -> Path:
        """Where unsaved edits go on quit and every 30 s: ``.<layer>.autosave.usda`` beside the layer."""
        return self.layer_path.with_name(f".{self.layer_path.stem}.autosave{self.layer_path.suffix}")

    def save_as(self, path: str | os.PathLike[str]) -> Path:
        """Write the edit layer to another path (checked first), which becomes the layer from now on.

        Raises:
            InputError: A bad or unwritable path (nothing written).
        """
        from modan_usd_viewer import span_layers
        from modan_usd_viewer.layer_access import check_save_path

        target = check_save_path(path, self.stage_path)
        written = span_layers.save(self, target)
        self.layer_path, self.read_only, self.dirty = target, None, False
        return written

    def autosave_pending(self) -> bool:
        """An autosave newer than the layer exists beside it (edits left unsaved by a crash or a quit)."""
        auto = self.autosave_path()
        if not auto.is_file():
            return False
        return not self.layer_path.exists() or auto.stat().st_mtime > self.layer_path.stat().st_mtime

    def restore_autosave(self) -> Path:
        """Put the autosave's content into the edit layer (unsaved until Save) and read the stage again.

        Raises:
            StageError: The autosave cannot be read (nothing changes).
        """
        from modan_usd.usd.recording_layers import load_into_root

        path = self.autosave_path()
        load_into_root(self.edit_stage, path)
        self._read_stage()
        self.dirty = True
        return path

    def discard_autosave(self) -> Path:
        """Delete the autosave (the layer stays as it is on disk)."""
        path = self.autosave_path()
        path.unlink(missing_ok=True)
        return path

    def autosave(self) -> Path:
        """Write the edit layer to :meth:`autosave_path` (the layer itself and ``dirty`` stay as they are)."""
        from modan_usd_viewer import span_layers

        return span_layers.save(self, self.autosave_path())

    def save(self) -> Path:
        """Write the edit layer atomically, recorded spans merged in (the input's layers are never written).

        Raises:
            InputError: The layer is read-only (:attr:`read_only`); :meth:`save_as` takes another path.
        """
        from modan_usd_viewer import span_layers

        if self.read_only:
            raise InputError(f"{self.read_only}; save the edits to another path")
        path = span_layers.save(self, self.layer_path)
        self.dirty = False
        return path
