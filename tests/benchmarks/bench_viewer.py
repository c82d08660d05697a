"""Viewer frame rate at 1280x720 under Xvfb with the IK on every mouse move (issue 7).

Runs ``modan view`` twice on the 54-DOF humanoid (a 96-frame walk) with a
script that pins both feet and then drags the right hand back and forth on
every frame (one IK solve per frame), once for a short and once for a long
run; the difference of the wall times over the difference of the frame
counts is the time per frame without start-up. A second pair turns Record
and Play on before the press, so the drag records one IK solve per played
frame (pins on their base-motion places, posture towards the base pose).

Run: ``python tests/benchmarks/bench_viewer.py`` or ``modan bench viewer``.
"""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _stage(folder: Path) -> Path:
    """The 54-DOF humanoid with a 96-frame walk (24 time codes per second), so a recording has playback."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from test_render_support import humanoid_stage, save

    stage, _ = humanoid_stage(54, frames=96)
    return save(stage, folder / "h54.usda")


def _script(frames: int, record: bool) -> list[dict]:
    events: list[dict] = [{"at": 3, "mouse_to_link": "LeftFoot"}, {"at": 4, "key": "p"},
                          {"at": 6, "mouse_to_link": "RightFoot"}, {"at": 7, "key": "p"}]
    if record:  # Record and Play before the press: the drag records one IK solve per played frame
        events += [{"at": 8, "action": "record"}, {"at": 8, "action": "play"}]
    events += [{"at": 9, "mouse_to_link": "RightHand"}, {"at": 10, "press": 0}]
    for f in range(12, frames - 2):
        step = 6 if (f // 20) % 2 == 0 else -6
        events.append({"at": f, "mouse_by": [step, step // 2]})
    events.append({"at": frames - 2, "release": 0})
    return events


def _run(stage: Path, frames: int, record: bool, folder: Path) -> float:
    script = folder / f"s{frames}{record}.json"
    script.write_text(json.dumps(_script(frames, record)))
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", sys.executable, "-m", "modan_usd.cli.main", "view",
           str(stage), "--frames", str(frames), "--script", str(script), "--layer", str(folder / "rec.usda"),
           "--autosave", "discard"]  # each run leaves an autosave (nothing is saved): no modal on the next
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    return time.perf_counter() - start


def run(repeats: int = 3) -> list[dict]:
    """Rows ``viewer-drag`` and ``viewer-record``: seconds per frame (fps in the row)."""
    if shutil.which("xvfb-run") is None:
        return [{"name": "viewer-drag", "skipped": "xvfb-run not installed", "n": 0}]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        stage = _stage(folder)
        for name, record in (("viewer-drag", False), ("viewer-record", True)):
            per_frame = []
            for _ in range(repeats):
                short, long = _run(stage, 60, record, folder), _run(stage, 360, record, folder)
                per_frame.append((long - short) / 300.0)
            med = statistics.median(per_frame)
            rows.append({"name": name, "median_s": med, "min_s": min(per_frame), "max_s": max(per_frame),
                         "n": repeats, "fps": round(1.0 / med, 1)})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
