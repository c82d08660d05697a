"""BVH motion capture files: parse and write, all frames at once.

A BVH file has a ``HIERARCHY`` (a tree of joints, each with an ``OFFSET``
from its parent in file units and a ``CHANNELS`` list) and a ``MOTION``
section (``Frames:``, ``Frame Time:`` in seconds, then one line of channel
values per frame: positions in file units, rotations in degrees).

Accepted: any channel order per joint (``Zrotation Xrotation Yrotation``,
``Xposition ... Zrotation``), any number of joints with position channels
(position channels replace the matching ``OFFSET`` components, as every
major importer does), ``End Site`` blocks, tabs or spaces, CRLF line ends,
names with namespaces (``mixamorig:Hips``) or spaces, braces on the keyword's
line. Errors name the file and the line (:class:`BvhError`).
"""

from __future__ import annotations

import io
import os
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from modan_usd.errors import InputError, unknown_name

CHANNELS: tuple[str, ...] = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CANONICAL = {name.lower(): name for name in CHANNELS}
#: The largest channel value read: 1e7 is 100 km in centimetres or 28000 turns in degrees; above it a value
#: is a damaged file (and would overflow the stage's 32-bit floats once scaled)
MAX_CHANNEL_VALUE = 1e7


class BvhError(InputError):
    """A BVH file that cannot be read; the message names the file and line."""


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class BvhJoint:
    """One joint of a BVH hierarchy.

    Attributes:
        name: The joint's name as written in the file (``mixamorig:Hips``).
        parent: Index of the parent joint, -1 for the root.
        offset: (3,) offset from the parent joint, file units.
        channels: Channel names in file order (canonical spelling, e.g. ``"Zrotation"``).
        end_sites: (k, 3) offsets of the joint's ``End Site`` children, file units.
        line: 1-based line of the joint's ``ROOT``/``JOINT`` keyword.
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...] = ()
    end_sites: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    line: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _frozen(np.reshape(self.offset, 3)))
        object.__setattr__(self, "end_sites", _frozen(np.reshape(self.end_sites, (-1, 3))))
        object.__setattr__(self, "channels", tuple(self.channels))

    @property
    def rotation_order(self) -> str:
        """Axes of the rotation channels in file order, e.g. ``"ZYX"`` (``""`` without rotations)."""
        return "".join(c[0] for c in self.channels if c.endswith("rotation"))

    @property
    def has_position(self) -> bool:
        """Whether the joint has any position channel."""
        return any(c.endswith("position") for c in self.channels)


@dataclass(frozen=True, eq=False)
class Bvh:
    """A parsed BVH file.

    Attributes:
        joints: Joints in file order (a parent precedes its children).
        frame_time_s: Time between frames, s.
        motion: (F, C) channel values per frame: positions in file units,
            rotations in degrees, in the order of the joints' channels.
        source: File name used in messages.
    """

    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    motion: np.ndarray
    source: str = "<bvh>"

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        motion = np.array(self.motion, dtype=float, ndmin=2)
        if motion.shape[1] != self.n_channels:
            raise BvhError(f"{self.source}: motion has {motion.shape[1]} channels; the hierarchy declares "
                           f"{self.n_channels}")
        motion.setflags(write=False)
        object.__setattr__(self, "motion", motion)

    @property
    def names(self) -> tuple[str, ...]:
        """Joint names in order."""
        return tuple(j.name for j in self.joints)

    @property
    def parents(self) -> np.ndarray:
        """(n,) parent index per joint, -1 for the root."""
        return np.array([j.parent for j in self.joints], dtype=int)

    @property
    def n_channels(self) -> int:
        """Number of channels per frame."""
        return sum(len(j.channels) for j in self.joints)

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second, rounded to an integer when within 0.1 % of one."""
        rate = 1.0 / self.frame_time_s
        return float(round(rate)) if abs(rate - round(rate)) <= 1e-3 * rate else rate

    @property
    def channel_starts(self) -> np.ndarray:
        """(n,) index of each joint's first channel in a frame."""
        counts = [len(j.channels) for j in self.joints]
        return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (the error lists the joints)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise unknown_name("joint", name, self.names) from None

    def channel(self, joint: int, name: str) -> np.ndarray | None:
        """(F,) values of one channel of a joint, or ``None`` if it has no such channel."""
        j = self.joints[joint]
        if name not in j.channels:
            return None
        return self.motion[:, self.channel_starts[joint] + j.channels.index(name)]

    def with_frames(self, frames: slice | np.ndarray) -> Bvh:
        """A copy holding only some frames."""
        return replace(self, motion=self.motion[frames])


# ----------------------------------------------------------------------------------------------- parsing


class _Tokens:
    """Whitespace tokens of the hierarchy with their line numbers; braces are tokens of their own."""

    def __init__(self, lines: list[str], source: str) -> None:
        self.items: list[tuple[str, int]] = []
        for number, line in enumerate(lines, start=1):
            for token in line.replace("{", " { ").replace("}", " } ").split():
                self.items.append((token, number))
        self.pos = 0
        self.source = source
        self.last_line = len(lines)

    def error(self, text: str, line: int | None = None) -> BvhError:
        return BvhError(f"{self.source} line {line if line is not None else self.line}: {text}")

    @property
    def line(self) -> int:
        return self.items[self.pos][1] if self.pos < len(self.items) else self.last_line

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.error(f"the file ends inside the hierarchy (expected {what}); is it truncated?")
        token = self.items[self.pos]
        self.pos += 1
        return token

    def expect(self, word: str) -> int:
        token, line = self.next(f"'{word}'")
        if token.lower() != word.lower():
            raise self.error(f"expected '{word}', found '{token}'", line)
        return line

    def rest_of_line(self, line: int, what: str) -> str:
        words = []
        while self.pos < len(self.items) and self.items[self.pos][1] == line and self.items[self.pos][0] != "{":
            words.append(self.items[self.pos][0])
            self.pos += 1
        if not words:
            raise self.error(f"{what} has no name", line)
        return " ".join(words)

    def numbers(self, n: int, what: str) -> np.ndarray:
        values = []
        for _ in range(n):
            token, line = self.next(f"{n} numbers for {what}")
            try:
                values.append(float(token))
            except ValueError:
                raise self.error(f"{what} needs {n} numbers; '{token}' is not a number", line) from None
        if not np.isfinite(values).all():
            raise self.error(f"{what} has a non-finite number")
        return np.array(values)


def _parse_joint(tokens: _Tokens, name: str, line: int, parent: int, joints: list[BvhJoint]) -> None:
    """Parse one ``{ ... }`` joint body (and its children) into ``joints``."""
    tokens.expect("{")
    index = len(joints)
    joints.append(BvhJoint(name, parent, np.zeros(3), (), np.zeros((0, 3)), line))
    offset, channels, ends = None, None, []
    while True:
        token, tline = tokens.next(f"'}}' closing joint '{name}'")
        key = token.upper()
        if key == "OFFSET":
            offset = tokens.numbers(3, f"OFFSET of joint '{name}'")
        elif key == "CHANNELS":
            count_token, cline = tokens.next("a channel count")
            if not count_token.isdigit():
                raise tokens.error(f"CHANNELS of joint '{name}' needs a count; found '{count_token}'", cline)
            channels = []
            for k in range(int(count_token)):
                if tokens.pos < len(tokens.items) and tokens.items[tokens.pos][1] != cline:
                    raise tokens.error(f"joint '{name}' declares {count_token} channels but lists {k}", cline)
                ch, chline = tokens.next(f"{count_token} channel names for joint '{name}'")
                canonical = _CANONICAL.get(ch.lower())
                if canonical is None:
                    raise tokens.error(f"joint '{name}' declares {count_token} channels but '{ch}' is not a channel "
                                       f"name (valid: {', '.join(CHANNELS)})", chline)
                if canonical in channels:
                    raise tokens.error(f"joint '{name}' lists channel {canonical} twice", chline)
                channels.append(canonical)
            if tokens.pos < len(tokens.items) and tokens.items[tokens.pos][1] == cline and \
                    tokens.items[tokens.pos][0].lower() in _CANONICAL:
                raise tokens.error(f"joint '{name}' declares {count_token} channels but lists more", cline)
        elif key == "JOINT":
            child = tokens.rest_of_line(tline, "JOINT")
            _parse_joint(tokens, child, tline, index, joints)
        elif key == "END":
            tokens.expect("Site")
            tokens.expect("{")
            tokens.expect("OFFSET")
            ends.append(tokens.numbers(3, f"End Site OFFSET of joint '{name}'"))
            tokens.expect("}")
        elif token == "}":
            break
        else:
            raise tokens.error(f"unexpected '{token}' in joint '{name}' (expected OFFSET, CHANNELS, JOINT, "
                               "End Site or '}')", tline)
    if offset is None:
        raise tokens.error(f"joint '{name}' has no OFFSET", line)
    joints[index] = BvhJoint(name, parent, offset, tuple(channels or ()), np.array(ends).reshape(-1, 3), line)


def _header_value(lines: list[str], start: int, label: str, source: str) -> tuple[str, int]:
    """The value after ``label`` on the first non-blank line from ``start``; returns it and the next line index."""
    i = start
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise BvhError(f"{source} line {len(lines)}: the file ends before '{label}'; is it truncated?")
    text = lines[i].strip()
    if not text.lower().startswith(label.lower()):
        raise BvhError(f"{source} line {i + 1}: expected '{label}', found '{text[:40]}'")
    return text[len(label):].strip(), i + 1


def _parse_motion(lines: list[str], start: int, n_channels: int, source: str) -> tuple[float, np.ndarray]:
    """The ``Frames:`` / ``Frame Time:`` header and the frame lines from line index ``start``."""
    frames_text, i = _header_value(lines, start, "Frames:", source)
    try:
        n_frames = int(frames_text)
    except ValueError:
        raise BvhError(f"{source} line {i}: 'Frames: {frames_text}' is not a frame count") from None
    if n_frames < 1:
        raise BvhError(f"{source} line {i}: the file declares {n_frames} frames; it needs at least 1")
    time_text, i = _header_value(lines, i, "Frame Time:", source)
    try:
        frame_time = float(time_text)
    except ValueError:
        raise BvhError(f"{source} line {i}: 'Frame Time: {time_text}' is not a number") from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise BvhError(f"{source} line {i}: Frame Time {time_text} must be a positive number of seconds")
    numbers = [k for k in range(i, len(lines)) if lines[k].strip()]
    if len(numbers) < n_frames:
        last = numbers[-1] + 1 if numbers else i
        raise BvhError(f"{source} line {last}: the file ends after {len(numbers)} of the {n_frames} frames "
                       "declared; is it truncated?")
    if len(numbers) > n_frames:
        raise BvhError(f"{source} line {numbers[n_frames] + 1}: more frame lines than the {n_frames} declared "
                       "(Frames:)")
    rows = [lines[k].split() for k in numbers]
    counts = np.fromiter((len(r) for r in rows), dtype=int, count=len(rows))
    bad = np.flatnonzero(counts != n_channels)
    if bad.size:
        k = int(bad[0])
        raise BvhError(f"{source} line {numbers[k] + 1}: frame {k} has {counts[k]} values; the hierarchy declares "
                       f"{n_channels} channels")
    try:
        motion = np.array([v for r in rows for v in r], dtype=float).reshape(n_frames, n_channels)
    except ValueError:
        for k, r in enumerate(rows):
            for v in r:
                try:
                    float(v)
                except ValueError:
                    raise BvhError(f"{source} line {numbers[k] + 1}: '{v}' is not a number") from None
        raise
    finite = np.isfinite(motion).all(axis=1)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        raise BvhError(f"{source} line {numbers[k] + 1}: frame {k} has a non-finite value")
    plausible = (np.abs(motion) <= MAX_CHANNEL_VALUE).all(axis=1)
    if not plausible.all():
        k = int(np.flatnonzero(~plausible)[0])
        worst = float(motion[k][np.argmax(np.abs(motion[k]))])
        raise BvhError(f"{source} line {numbers[k] + 1}: frame {k} has the value {worst:g}, beyond any unit's "
                       f"range (at most {MAX_CHANNEL_VALUE:g} in size)")
    return frame_time, motion


def parse_bvh(text: str, source: str = "<bvh>") -> Bvh:
    """Parse the text of a BVH file.

    Args:
        text: The whole file.
        source: Name used in error messages.

    Returns:
        The parsed file.

    Raises:
        BvhError: With the line number, for a truncated file, a wrong
            channel count, an unknown channel, a non-number, a missing section.
    """
    lines = text.splitlines()
    motion_at = next((i for i, line in enumerate(lines) if line.strip().upper().startswith("MOTION")), None)
    head = lines if motion_at is None else lines[:motion_at]
    tokens = _Tokens(head, source)
    first, line = tokens.next("HIERARCHY")
    if first.upper() != "HIERARCHY":
        raise tokens.error(f"a BVH file starts with HIERARCHY; found '{first}'", line)
    joints: list[BvhJoint] = []
    line = tokens.expect("ROOT")
    _parse_joint(tokens, tokens.rest_of_line(line, "ROOT"), line, -1, joints)
    if tokens.pos < len(tokens.items):
        token, line = tokens.items[tokens.pos]
        what = "a second ROOT (MODAN reads one skeleton per file)" if token.upper() == "ROOT" else f"'{token}'"
        raise tokens.error(f"unexpected {what} after the root joint's closing brace", line)
    if motion_at is None:
        raise BvhError(f"{source} line {len(lines)}: the file has no MOTION section; is it truncated?")
    seen: set[str] = set()
    for joint in joints:
        if joint.name in seen:
            raise BvhError(f"{source} line {joint.line}: joint name '{joint.name}' is used twice")
        seen.add(joint.name)
    n_channels = sum(len(j.channels) for j in joints)
    frame_time, motion = _parse_motion(lines, motion_at + 1, n_channels, source)
    return Bvh(tuple(joints), frame_time, motion, source)


def read_bvh(path: str | os.PathLike[str]) -> Bvh:
    """Read and parse a BVH file (UTF-8, or Latin-1 when it is not valid UTF-8).

    Raises:
        BvhError: For a missing or unreadable file, or any parse error.
    """
    path = Path(path)
    if not path.exists():
        raise BvhError(f"'{path}' does not exist")
    if path.is_dir():
        raise BvhError(f"'{path}' is a folder, not a BVH file")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return parse_bvh(text, path.name)


# ----------------------------------------------------------------------------------------------- writing


def _number(value: float) -> str:
    text = f"{value:.6f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def format_bvh(bvh: Bvh) -> str:
    """The text of a BVH file (tabs for indentation, 6 decimals for values)."""
    out = io.StringIO()
    out.write("HIERARCHY\n")
    children: list[list[int]] = [[] for _ in bvh.joints]
    for i, joint in enumerate(bvh.joints):
        if joint.parent >= 0:
            children[joint.parent].append(i)

    def write(i: int, depth: int) -> None:
        joint, pad = bvh.joints[i], "\t" * depth
        out.write(f"{pad}{'ROOT' if joint.parent < 0 else 'JOINT'} {joint.name}\n{pad}{{\n")
        out.write(f"{pad}\tOFFSET {' '.join(_number(v) for v in joint.offset)}\n")
        if joint.channels:
            out.write(f"{pad}\tCHANNELS {len(joint.channels)} {' '.join(joint.channels)}\n")
        for k in children[i]:
            write(k, depth + 1)
        for end in joint.end_sites:
            out.write(f"{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {' '.join(_number(v) for v in end)}\n{pad}\t}}\n")
        out.write(f"{pad}}}\n")

    write(0, 0)
    out.write(f"MOTION\nFrames: {bvh.n_frames}\nFrame Time: {bvh.frame_time_s:.10g}\n")
    np.savetxt(out, np.where(np.abs(bvh.motion) < 5e-7, 0.0, bvh.motion), fmt="%.6f", delimiter=" ")
    return out.getvalue()


def write_bvh(path: str | os.PathLike[str], bvh: Bvh) -> Path:
    """Write a BVH file atomically (temporary file in the same folder, then a rename).

    Returns:
        The path written.

    Raises:
        InputError: When the folder does not exist or is not writable.
    """
    path = Path(path)
    folder = path.resolve().parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise InputError(f"cannot write '{path}': folder '{folder}' does not exist or is not writable")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".bvh", dir=folder)
    try:
        with os.fdopen(fd, "w", newline="\n") as f:
            f.write(format_bvh(bvh))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
