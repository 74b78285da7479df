"""BVH (Biovision hierarchy) reading, writing and forward kinematics.

The parser honours each joint's own ``CHANNELS`` line: any number of rotation channels in any order,
position channels anywhere in the list (they are kept but not needed for rotations), ``End Site``
blocks (their offsets are kept per joint), and exactly one ``ROOT``.  Rotation channels compose in
the order listed (intrinsic): ``R_local = R_c1 @ R_c2 @ R_c3``; a joint's global rotation is
``G_parent @ R_local`` and its position ``P_parent + G_parent @ offset``.

Every parse error raises :class:`~b2h_robot.formats.clip.ClipFormatError` naming the file and the
line.  The values are kept in degrees and scene units exactly as in the file; re-expression in the
canonical skeleton happens in :mod:`b2h_robot.formats.reexpress`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from b2h_robot.formats.clip import FPS_RANGE, ClipFormatError, fps_problem
from b2h_robot.formats.files import read_text_file
from b2h_robot.skeleton.rotations import axis_rotation

ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
_ALL_CHANNELS = {c.lower(): c for c in ROTATION_CHANNELS + POSITION_CHANNELS}


def snap_fps(frame_time_s: float) -> float:
    """``1 / frame_time_s``, snapped to the nearest integer when within 0.1 % (``0.03333`` s -> 30 fps)."""
    try:
        fps = 1.0 / frame_time_s
    except (ZeroDivisionError, OverflowError):  # 0, or a subnormal Frame Time
        return math.inf
    if not math.isfinite(fps) or fps <= 0:
        return fps
    r = round(fps)
    return float(r) if r > 0 and abs(fps - r) / r < 1e-3 else fps


@dataclass
class BvhSkeleton:
    """Joint hierarchy of a BVH file; joints are in file order (a parent precedes its children)."""

    names: list[str]
    parents: list[int]  # -1 for the root
    offsets: np.ndarray  # (J, 3) rest offsets in the file's units
    channels: list[tuple[str, ...]]  # per joint, canonical channel spellings, file order
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)  # joint index -> End Site offset

    def __post_init__(self) -> None:
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        if not (len(self.names) == len(self.parents) == len(self.offsets) == len(self.channels)):
            raise ValueError("BvhSkeleton: names, parents, offsets and channels differ in length")
        self._index = {n: i for i, n in enumerate(self.names)}
        starts = np.cumsum([0] + [len(c) for c in self.channels])
        self.channel_start = starts[:-1]
        self.n_channels = int(starts[-1])

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"joint {name!r} is not in the skeleton") from None

    def has(self, name: str) -> bool:
        return name in self._index

    def children(self, j: int) -> list[int]:
        return [i for i, p in enumerate(self.parents) if p == j]

    def rest_positions(self) -> np.ndarray:
        """World positions (J, 3) of every joint with all channels zero (the file's rest pose)."""
        pos = np.zeros((self.n_joints, 3))
        for j, p in enumerate(self.parents):
            pos[j] = self.offsets[j] if p < 0 else pos[p] + self.offsets[j]
        return pos


@dataclass
class BvhMotion:
    skeleton: BvhSkeleton
    frame_time_s: float
    values: np.ndarray  # (T, n_channels) as in the file (degrees, scene units)
    path: str = "<bvh>"

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def fps(self) -> float:
        """Frame rate; snapped to the nearest integer when within 0.1% (``0.03333`` s -> 30 fps)."""
        return snap_fps(self.frame_time_s)

    def joint_channels(self, j: int) -> np.ndarray:
        s = self.skeleton.channel_start[j]
        return self.values[:, s : s + len(self.skeleton.channels[j])]

    def local_rotations(self) -> np.ndarray:
        """Local rotation matrices (T, J, 3, 3) from each joint's rotation channels, in its own order."""
        sk = self.skeleton
        t = self.n_frames
        out = np.broadcast_to(np.eye(3), (t, sk.n_joints, 3, 3)).copy()
        for j in range(sk.n_joints):
            vals = self.joint_channels(j)
            r = None
            for k, ch in enumerate(sk.channels[j]):
                if ch in ROTATION_CHANNELS:
                    m = axis_rotation(ch[0], np.radians(vals[:, k]))
                    r = m if r is None else r @ m
            if r is not None:
                out[:, j] = r
        return out

    def global_rotations(self) -> np.ndarray:
        """Global rotation matrices (T, J, 3, 3) by forward kinematics."""
        return global_from_local(self.skeleton.parents, self.local_rotations())


def global_from_local(parents: list[int], local: np.ndarray) -> np.ndarray:
    glob = np.empty_like(local)
    for j, p in enumerate(parents):
        glob[..., j, :, :] = local[..., j, :, :] if p < 0 else glob[..., p, :, :] @ local[..., j, :, :]
    return glob


def fk_positions(skeleton: BvhSkeleton, glob: np.ndarray) -> np.ndarray:
    """Joint positions (T, J, 3) from global rotations, using the rest OFFSETs (root at its offset)."""
    t = glob.shape[0]
    pos = np.zeros((t, skeleton.n_joints, 3))
    for j, p in enumerate(skeleton.parents):
        if p < 0:
            pos[:, j] = skeleton.offsets[j]
        else:
            pos[:, j] = pos[:, p] + np.einsum("tij,j->ti", glob[:, p], skeleton.offsets[j])
    return pos


# --------------------------------------------------------------------------------------------- parse


class _Tokens:
    def __init__(self, path: str, lines: list[str]):
        self.path = path
        self.toks: list[tuple[str, int]] = []
        self.motion_line = None
        for i, line in enumerate(lines, 1):
            stripped = line.strip()
            if stripped.upper() == "MOTION" or stripped.upper().startswith("MOTION "):
                self.motion_line = i
                break
            for tok in stripped.replace("{", " { ").replace("}", " } ").split():
                self.toks.append((tok, i))
        self.pos = 0
        self.last_line = len(lines)

    def error(self, line: int | None, msg: str) -> ClipFormatError:
        return ClipFormatError(f"{self.path}:{line if line is not None else '?'}: {msg}")

    def peek(self) -> tuple[str, int] | None:
        return self.toks[self.pos] if self.pos < len(self.toks) else None

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.toks):
            line = self.motion_line or self.last_line
            raise self.error(line, f"unexpected end of HIERARCHY, expected {what}")
        tok = self.toks[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok.upper() != word.upper():
            raise self.error(line, f"expected {word!r}, got {tok!r}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            v = float(tok)
        except ValueError:
            raise self.error(line, f"{what}: not a number: {tok!r}") from None
        if not math.isfinite(v):
            raise self.error(line, f"{what}: non-finite value {tok!r}")
        return v


def _parse_joint(tk: _Tokens, name: str, name_line: int, parent: int, acc: dict) -> None:
    if name in acc["index"]:
        raise tk.error(name_line, f"duplicate joint name {name!r} (first defined on line {acc['index'][name][1]})")
    j = len(acc["names"])
    acc["index"][name] = (j, name_line)
    acc["names"].append(name)
    acc["parents"].append(parent)
    acc["offsets"].append(None)
    acc["channels"].append(())
    tk.expect("{")
    while True:
        tok, line = tk.next("'}' closing joint " + repr(name))
        key = tok.upper()
        if key == "}":
            break
        if key == "OFFSET":
            acc["offsets"][j] = [tk.number(f"OFFSET of joint {name!r}") for _ in range(3)]
        elif key == "CHANNELS":
            n_tok, n_line = tk.next("channel count")
            try:
                n = int(n_tok)
            except ValueError:
                raise tk.error(n_line, f"CHANNELS of joint {name!r}: count is not an integer: {n_tok!r}") from None
            if not 0 <= n <= 6:
                raise tk.error(n_line, f"CHANNELS of joint {name!r}: count must be 0..6, got {n}")
            chans = []
            for _ in range(n):
                c_tok, c_line = tk.next("channel name")
                canon = _ALL_CHANNELS.get(c_tok.lower())
                if canon is None:
                    raise tk.error(c_line, f"joint {name!r}: unknown channel {c_tok!r}")
                if canon in chans:
                    raise tk.error(c_line, f"joint {name!r}: channel {canon} listed twice")
                chans.append(canon)
            acc["channels"][j] = tuple(chans)
        elif key == "JOINT":
            child, child_line = tk.next("joint name")
            _parse_joint(tk, child, child_line, j, acc)
        elif key == "END":
            tk.expect("Site")
            tk.expect("{")
            tk.expect("OFFSET")
            acc["end_sites"][j] = [tk.number(f"End Site OFFSET of joint {name!r}") for _ in range(3)]
            tk.expect("}")
        elif key == "ROOT":
            raise tk.error(line, "ROOT inside a joint block (unbalanced braces?)")
        else:
            raise tk.error(line, f"unexpected token {tok!r} in joint {name!r}")
    if acc["offsets"][j] is None:
        raise tk.error(name_line, f"joint {name!r} has no OFFSET")


def parse_bvh_text(text: str, path: str = "<bvh>") -> BvhMotion:
    """Parse BVH text; ``path`` is only used in error messages."""
    lines = text.splitlines()
    tk = _Tokens(path, lines)
    if tk.motion_line is None:
        raise tk.error(len(lines), "no MOTION section (file truncated?)")
    tok, line = tk.next("HIERARCHY")
    if tok.upper() != "HIERARCHY":
        raise tk.error(line, f"expected HIERARCHY, got {tok!r}")
    acc: dict = {"names": [], "parents": [], "offsets": [], "channels": [], "end_sites": {}, "index": {}}
    tok, line = tk.next("ROOT")
    if tok.upper() != "ROOT":
        raise tk.error(line, f"expected ROOT, got {tok!r}")
    root_name, root_line = tk.next("root name")
    _parse_joint(tk, root_name, root_line, -1, acc)
    extra = tk.peek()
    if extra is not None:
        if extra[0].upper() == "ROOT":
            raise tk.error(extra[1], "a second ROOT: files with several skeletons are not supported")
        raise tk.error(extra[1], f"unexpected token {extra[0]!r} after the root joint")
    skeleton = BvhSkeleton(
        names=acc["names"],
        parents=acc["parents"],
        offsets=np.array(acc["offsets"], dtype=np.float64),
        channels=acc["channels"],
        end_sites={k: np.array(v) for k, v in acc["end_sites"].items()},
    )
    values, frame_time = _parse_motion(lines, tk.motion_line, skeleton.n_channels, path)
    return BvhMotion(skeleton=skeleton, frame_time_s=frame_time, values=values, path=path)


def _header_value(lines: list[str], i: int, key: str, path: str) -> str:
    if i >= len(lines):
        raise ClipFormatError(f"{path}:{i}: truncated MOTION block: missing '{key}:' line")
    line = lines[i].strip()
    head, sep, rest = line.partition(":")
    if not sep or " ".join(head.split()).lower() != key.lower():
        raise ClipFormatError(f"{path}:{i + 1}: expected '{key}: ...', got {line[:60]!r}")
    return rest.strip()


def _parse_motion(lines: list[str], motion_line: int, n_channels: int, path: str) -> tuple[np.ndarray, float]:
    i = motion_line  # index of the line after MOTION (0-based)
    frames_s = _header_value(lines, i, "Frames", path)
    try:
        n_frames = int(frames_s)
    except ValueError:
        raise ClipFormatError(f"{path}:{i + 1}: Frames: not an integer: {frames_s!r}") from None
    if n_frames < 0:
        raise ClipFormatError(f"{path}:{i + 1}: Frames: must be >= 0, got {n_frames}")
    ft_s = _header_value(lines, i + 1, "Frame Time", path)
    try:
        frame_time = float(ft_s)
    except ValueError:
        raise ClipFormatError(f"{path}:{i + 2}: bad Frame Time: not a number: {ft_s!r}") from None
    if not math.isfinite(frame_time) or frame_time <= 0:
        raise ClipFormatError(f"{path}:{i + 2}: bad Frame Time: must be positive and finite, got {ft_s!r}")
    fps = snap_fps(frame_time)
    problem = fps_problem(fps)
    if problem is not None:
        lo, hi = FPS_RANGE
        raise ClipFormatError(
            f"{path}:{i + 2}: bad Frame Time: {ft_s} s; 1 / Frame Time {problem} "
            f"(Frame Time {1 / hi:g} to {1 / lo:g} s)"
        )
    first = i + 2  # 0-based index of the first frame line
    body = [(k, ln) for k, ln in enumerate(lines[first:], first) if ln.strip()]
    if len(body) > n_frames:
        k = body[n_frames][0]
        raise ClipFormatError(
            f"{path}:{k + 1}: MOTION block has {len(body)} frame lines but the header says Frames: {n_frames}"
        )
    values = np.empty((len(body), n_channels))
    for f, (k, ln) in enumerate(body):
        parts = ln.split()
        if len(parts) != n_channels:
            raise ClipFormatError(
                f"{path}:{k + 1}: frame {f}: expected {n_channels} values (from the CHANNELS lines), got {len(parts)}"
            )
        try:
            row = [float(p) for p in parts]
        except ValueError:
            bad = next(p for p in parts if not _is_float(p))
            raise ClipFormatError(f"{path}:{k + 1}: frame {f}: not a number: {bad!r}") from None
        values[f] = row
    if len(body) < n_frames:
        end = body[-1][0] + 1 if body else first
        raise ClipFormatError(
            f"{path}:{end}: truncated MOTION block: header says {n_frames} frames, found {len(body)}"
        )
    if not np.all(np.isfinite(values)):
        f, c = np.argwhere(~np.isfinite(values))[0]
        k = body[f][0]
        raise ClipFormatError(f"{path}:{k + 1}: frame {f}: non-finite value (NaN or inf) in channel {c}")
    return values, frame_time


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_bvh(path: str | Path) -> BvhMotion:
    """Read and parse a BVH file; errors name the file and the line."""
    path = Path(path)
    return parse_bvh_text(read_text_file(path, "BVH text", expected="ASCII or UTF-8", lenient=True), str(path))


# --------------------------------------------------------------------------------------------- write


def _fmt(v: float) -> str:
    s = f"{v:.6f}"
    return "0.000000" if s == "-0.000000" else s


def format_bvh(motion: BvhMotion) -> str:
    sk = motion.skeleton
    out = ["HIERARCHY"]
    order: list[int] = []  # joints in the order the hierarchy is written (depth first)

    def emit(j: int, depth: int) -> None:
        order.append(j)
        ind = "\t" * depth
        kind = "ROOT" if sk.parents[j] < 0 else "JOINT"
        out.append(f"{ind}{kind} {sk.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET " + " ".join(_fmt(v) for v in sk.offsets[j]))
        if sk.channels[j]:
            out.append(f"{ind}\tCHANNELS {len(sk.channels[j])} " + " ".join(sk.channels[j]))
        for c in sk.children(j):
            emit(c, depth + 1)
        if j in sk.end_sites:
            out.append(f"{ind}\tEnd Site")
            out.append(f"{ind}\t{{")
            out.append(f"{ind}\t\tOFFSET " + " ".join(_fmt(v) for v in sk.end_sites[j]))
            out.append(f"{ind}\t}}")
        out.append(f"{ind}}}")

    roots = [j for j, p in enumerate(sk.parents) if p < 0]
    if len(roots) != 1:
        raise ValueError(f"BVH writer: expected exactly one root joint, got {len(roots)}")
    emit(roots[0], 0)
    out.append("MOTION")
    out.append(f"Frames: {motion.n_frames}")
    out.append(f"Frame Time: {motion.frame_time_s:.8f}")
    cols = np.concatenate(
        [np.arange(sk.channel_start[j], sk.channel_start[j] + len(sk.channels[j]), dtype=np.int64) for j in order]
    )
    for row in np.asarray(motion.values)[:, cols]:
        out.append(" ".join(_fmt(v) for v in row))
    return "\n".join(out) + "\n"


def write_bvh(path: str | Path, motion: BvhMotion) -> Path:
    """Write ``motion`` as a BVH file (joints are written depth first; channel columns follow them)."""
    if not np.all(np.isfinite(motion.values)):
        raise ValueError("BVH writer: values hold NaN or inf")
    if motion.values.ndim != 2 or motion.values.shape[1] != motion.skeleton.n_channels:
        raise ValueError(
            f"BVH writer: values must have shape (T, {motion.skeleton.n_channels}), got {motion.values.shape}"
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(format_bvh(motion), encoding="utf-8")
    return path


def channels_from_local(skeleton: BvhSkeleton, local: np.ndarray, positions: np.ndarray | None = None) -> np.ndarray:
    """Channel values (T, C) (degrees) for local rotations (T, J, 3, 3), in each joint's own channel order.

    Joints need exactly three distinct rotation channels (or none).  Position channels get the joint's
    OFFSET, or ``positions[:, j]`` when given (e.g. the root translation).
    """
    from b2h_robot.skeleton.rotations import matrix_to_euler

    t = local.shape[0]
    vals = np.zeros((t, skeleton.n_channels))
    for j in range(skeleton.n_joints):
        chans = skeleton.channels[j]
        s = skeleton.channel_start[j]
        rot = [c for c in chans if c in ROTATION_CHANNELS]
        if rot:
            if len(rot) != 3:
                raise ValueError(f"joint {skeleton.names[j]!r}: writer needs 3 rotation channels, has {rot}")
            order = "".join(c[0] for c in rot)
            eul = np.degrees(matrix_to_euler(local[:, j], order))
        for k, c in enumerate(chans):
            if c in ROTATION_CHANNELS:
                vals[:, s + k] = eul[:, rot.index(c)]
            else:
                axis = "XYZ".index(c[0])
                src = positions[:, j] if positions is not None else np.broadcast_to(skeleton.offsets[j], (t, 3))
                vals[:, s + k] = src[:, axis]
    return vals
