"""The viewer's saving actions (a mixin of :class:`~modan_usd_viewer.app.App`): save, save as, autosave.

Save writes the layer atomically; a read-only layer (or a failing save)
opens the save-as modal instead (:mod:`modan_usd_viewer.layer_access`). An
autosave beside the layer is written every 30 s while there are unsaved
edits and on quit; one newer than the layer is offered on the next start
(restore / discard).
"""

from __future__ import annotations

import time
from typing import Any

from modan_usd.errors import ModanError

AUTOSAVE_S = 30.0


class SavingActions:
    """Save, save as, autosave; mixed into the app (uses its ``doc``, ``state``, ``messages``...)."""

    doc: Any
    state: Any
    drag: Any
    live_q: Any
    messages: list[str]
    save_as_open: bool
    save_as_error: str
    save_as_path: str
    autosave_offer: bool
    _last_autosave: float

    def _refresh(self) -> None:  # provided by the app
        raise NotImplementedError

    def restore_autosave(self) -> None:
        """Take the autosave's edits into the layer (unsaved until Save) and show them."""
        self.autosave_offer = False
        try:
            path = self.doc.restore_autosave()
        except ModanError as exc:
            self.state.status = f"could not restore the autosave: {exc}"
            return
        s = self.state
        s.start, s.end, s.fps = self.doc.start, self.doc.end, self.doc.fps
        s.time = min(max(s.time, s.start), s.end)
        self.live_q = None
        self._refresh()
        s.status = f"restored the unsaved edits of {path.name}; Save writes them into {self.doc.layer_path.name}"
        self.messages.append(f"restored the autosave {path}")

    def discard_autosave(self) -> None:
        """Delete the autosave and go on with the layer as saved."""
        self.autosave_offer = False
        try:
            path = self.doc.discard_autosave()
        except OSError as exc:
            self.state.status = f"could not delete the autosave: {exc.strerror or exc}"
            return
        self.state.status = f"discarded {path.name}"
        self.messages.append(f"discarded the autosave {path}")

    def save(self) -> None:
        """Save the edit layer atomically; a read-only layer (or a failing save) asks for another path."""
        try:
            self.state.status = f"saved {self.doc.save()}"
        except Exception as exc:  # a read-only layer, a full disk: say so, keep the edits, offer another path
            self.state.status = f"save failed: {exc}"
            self.save_as_error = str(exc)
            if not self.save_as_path:
                from modan_usd_viewer.layer_access import suggest_path

                self.save_as_path = str(suggest_path(self.doc.layer_path))
            self.save_as_open = True

    def save_as(self, path: str) -> bool:
        """Save the edit layer to another path (the layer from now on); a bad path keeps the modal open."""
        self.save_as_path = str(path)
        try:
            written = self.doc.save_as(path)
        except (ModanError, OSError) as exc:
            self.save_as_error = str(exc)
            self.state.status = f"save failed: {exc}"
            return False
        self.save_as_open, self.save_as_error = False, ""
        self.state.status = f"saved {written} (the layer from now on)"
        return True

    def before_exit(self) -> None:
        """Unsaved edits are never lost silently: write the autosave and say where it is."""
        if self.doc.dirty and self.doc.kin is not None:
            try:
                path = self.doc.autosave()
                self.messages.append(
                    f"unsaved edits were written to {path}; save them with Save (Ctrl+S) "
                    f"or copy that file over {self.doc.layer_path}"
                )
            except Exception as exc:
                self.messages.append(f"unsaved edits could not be autosaved: {exc}")

    def _autosave_tick(self) -> None:
        now = time.monotonic()
        if self.doc.dirty and now - self._last_autosave >= AUTOSAVE_S and self.drag is None:
            self._last_autosave = now
            try:
                self.doc.autosave()
            except Exception as exc:
                self.state.status = f"autosave failed: {exc}"
