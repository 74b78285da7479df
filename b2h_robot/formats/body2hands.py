"""Body2Hands training windows (``full_bodies2.npy`` + ``full_hands2.npy``) -> canonical windows.

Layout (from the public Body2Hands code, facebookresearch/body2hands ``utils/load_utils.py``):

* 6D = the first two columns of the rotation matrix, first column first (``[m[:, 0], m[:, 1]]``),
  which is exactly :func:`b2h_robot.skeleton.rotations.matrix_to_6d`.
* ``full_bodies2.npy`` (N, 64, 6 * J).  The official loader keeps body joints 12..17 (``ARMS_ONLY``)
  when J > 6; a file with exactly 36 values per frame is taken as the 6 arm joints already, in the
  Body2Hands arm order ``left_collar, right_collar, left_shoulder, right_shoulder, left_elbow,
  right_elbow`` (= :data:`~b2h_robot.skeleton.joints.ARM_JOINTS`).
* ``full_hands2.npy`` (N, 64, 252) = 42 Adam joints x 6D.  Body2Hands writes them back into the
  62-joint Adam pose as its last 42 joints, i.e. Adam joints 20..61: the left wrist, the right wrist,
  then 20 left-hand finger joints and 20 right-hand finger joints.

Adam's fingers have 4 joints each (5 fingers x 4 = 20 per hand), the 4th being the fingertip (its
rotation is always zero in Adam's hand pose prior: joints 3, 7, 11, 15 and 19 of each hand).  We map
by anatomy: Adam finger joint 1 -> our ``<finger>1`` (MCP; thumb CMC), 2 -> ``<finger>2`` (PIP; thumb
MCP), 3 -> ``<finger>3`` (DIP; thumb IP), 4 (tip) is dropped.  Adam's finger order is taken to be
thumb, index, middle, ring, pinky (the OpenPose hand order Adam's hand was built on).

Rotation convention: the official SMPL plug-in (``smplx_plugin/demo.py``) negates SMPL axis-angles
before feeding them to the Body2Hands model, i.e. an Adam rotation is the transpose of the SMPL one.
We therefore transpose every rotation (``R_canonical = R_adam.T``) for arms and hands alike.  We had
no Body2Hands data to check this against; the finger order, the per-joint frames of Adam's hand and
the transpose are the documented assumptions of this reader (:data:`ADAM_TRANSPOSE` switches the
transpose off).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from b2h_robot.formats.clip import ClipFormatError, load_npy
from b2h_robot.skeleton.joints import FINGERS, HAND_JOINTS, N_ARM, N_HAND
from b2h_robot.skeleton.rotations import matrix_to_aa, sixd_to_matrix

ADAM_TRANSPOSE = True
#: Body2Hands ``ARMS_ONLY`` indices into a full ``full_bodies2.npy`` body.
B2H_ARMS_ONLY = (12, 13, 14, 15, 16, 17)
ADAM_FINGER_ORDER = ("thumb", "index", "middle", "ring", "pinky")
N_ADAM_HAND_JOINTS = 42  # 2 wrists + 2 x 20 finger joints


def _adam_hand_index() -> np.ndarray:
    """(2, 16) index into the 42 Adam hand joints for each canonical hand joint (left, right)."""
    idx = np.zeros((2, N_HAND), dtype=np.int64)
    for side in (0, 1):
        idx[side, 0] = side  # wrists come first: left, right
        base = 2 + 20 * side
        for fi, finger in enumerate(ADAM_FINGER_ORDER):
            for k in (1, 2, 3):
                idx[side, HAND_JOINTS.index(f"{finger}{k}")] = base + 4 * fi + (k - 1)
    return idx


ADAM_HAND_INDEX = _adam_hand_index()
assert set(ADAM_FINGER_ORDER) == set(FINGERS)


def _to_aa(m: np.ndarray) -> np.ndarray:
    if ADAM_TRANSPOSE:
        m = np.swapaxes(m, -1, -2)
    return matrix_to_aa(m)


def arms_from_b2h(bodies: np.ndarray, where: str = "full_bodies2.npy") -> np.ndarray:
    """(N, T, 6J) Body2Hands body windows -> canonical arms axis-angle (N, T, 6, 3)."""
    b = np.asarray(bodies, dtype=np.float64)
    if b.ndim != 3 or b.shape[2] % 6 or b.shape[2] < 36:
        raise ClipFormatError(f"{where}: expected shape (N, T, 36) or (N, T, 6*J), got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ClipFormatError(f"{where}: holds non-finite values (NaN or inf)")
    b = b.reshape(b.shape[0], b.shape[1], -1, 6)
    if b.shape[2] != N_ARM:
        if b.shape[2] <= max(B2H_ARMS_ONLY):
            raise ClipFormatError(f"{where}: {b.shape[2]} joints per frame: neither 6 arm joints nor a full body")
        b = b[:, :, list(B2H_ARMS_ONLY)]
    try:
        return _to_aa(sixd_to_matrix(b))
    except ValueError as e:
        raise ClipFormatError(f"{where}: {e}") from None


def hands_from_b2h(hands: np.ndarray, where: str = "full_hands2.npy") -> np.ndarray:
    """(N, T, 252) Body2Hands hand windows -> canonical hands axis-angle (N, T, 2, 16, 3)."""
    h = np.asarray(hands, dtype=np.float64)
    if h.ndim != 3 or h.shape[2] != N_ADAM_HAND_JOINTS * 6:
        raise ClipFormatError(f"{where}: expected shape (N, T, {N_ADAM_HAND_JOINTS * 6}), got {h.shape}")
    if not np.all(np.isfinite(h)):
        raise ClipFormatError(f"{where}: holds non-finite values (NaN or inf)")
    h = h.reshape(h.shape[0], h.shape[1], N_ADAM_HAND_JOINTS, 6)[:, :, ADAM_HAND_INDEX]  # (N, T, 2, 16, 6)
    try:
        return _to_aa(sixd_to_matrix(h))
    except ValueError as e:
        raise ClipFormatError(f"{where}: {e}") from None


def _load(path: Path, mmap_mode: str | None = None) -> np.ndarray:
    if not path.is_file():
        raise ClipFormatError(
            f"{path}: file not found (a Body2Hands take folder holds full_bodies2.npy and full_hands2.npy)"
        )
    return load_npy(path, mmap_mode=mmap_mode)


def body2hands_candidates(p: Path) -> list[Path]:
    """Every Body2Hands data folder at or under ``p`` (``p`` itself, ``<speaker>/train``,
    ``video_data/<speaker>/train``): the folders holding a ``full_bodies2.npy``, usable or not."""
    if (p / "full_bodies2.npy").is_file():
        return [p]
    found = [*p.glob("*/train/full_bodies2.npy"), *p.glob("video_data/*/train/full_bodies2.npy")]
    return sorted(f.parent for f in found)


def pair_problem(bodies_shape: tuple[int, ...], hands_shape: tuple[int, ...]) -> tuple[str, str] | None:
    """What is wrong with a take's two arrays taken together, as ``(file name, what)``: each must hold windows,
    ``(N, T, C)``, and the two the same number of windows of the same length; None when they do.  (The channels
    are the readers' to check: :func:`arms_from_b2h`, :func:`hands_from_b2h`.)"""
    for name, shape, channels in (("full_bodies2.npy", bodies_shape, "36"),
                                  ("full_hands2.npy", hands_shape, str(N_ADAM_HAND_JOINTS * 6))):  # fmt: skip
        if len(shape) != 3:
            return name, f"expected windows of shape (N, T, {channels}), got shape {tuple(shape)}"
    if bodies_shape[:2] != hands_shape[:2]:
        return "full_hands2.npy", (f"{hands_shape[0]} windows of {hands_shape[1]} frames, but full_bodies2.npy "
                                   f"holds {bodies_shape[0]} of {bodies_shape[1]}: the two files must pair up")
    return None


def body2hands_problem(folder: Path) -> tuple[Path, str] | None:
    """Why the Body2Hands take ``folder`` cannot be used, as ``(file, what is wrong)``; None when it can.

    Reads only the two files' ``.npy`` headers (memory-mapped) and their first window, so it is cheap on
    the whole release: a missing, empty, truncated or non-``.npy`` file, a wrong shape, no windows, or
    window counts that differ between ``full_bodies2.npy`` and ``full_hands2.npy``.
    """
    arrays = []
    for name in ("full_bodies2.npy", "full_hands2.npy"):
        f = folder / name
        try:
            arrays.append(_load(f, mmap_mode="r"))
        except ClipFormatError as e:
            return f, _without_prefix(str(e), f)
    bodies, hands = arrays
    for f, arr in zip(("full_bodies2.npy", "full_hands2.npy"), arrays, strict=True):
        if arr.ndim == 3 and arr.shape[0] == 0:
            return folder / f, f"no windows (shape {arr.shape})"
    problem = pair_problem(bodies.shape, hands.shape)
    if problem is not None:
        return folder / problem[0], problem[1]
    for f, arr, check in (("full_bodies2.npy", bodies, arms_from_b2h), ("full_hands2.npy", hands, hands_from_b2h)):
        try:
            check(np.asarray(arr[:1]), str(folder / f))  # the reader's checks (shape, values), on one window
        except ClipFormatError as e:
            return folder / f, _without_prefix(str(e), folder / f)
    return None


def _without_prefix(msg: str, path: Path) -> str:
    head = f"{path}: "
    return msg[len(head):] if msg.startswith(head) else msg


def body2hands_takes(p: Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    """The usable Body2Hands data folders at or under ``p`` and the skipped ones as ``(file, reason)``."""
    good, bad = [], []
    for d in body2hands_candidates(p):
        problem = body2hands_problem(d)
        if problem is None:
            good.append(d)
        else:
            bad.append(problem)
    return good, bad


class Body2HandsScan:
    """One scan of the Body2Hands takes at or under ``root``: the usable folders (``good``), the skipped ones as
    ``(file, reason)`` (``bad``, from :func:`body2hands_takes` unless given), and which of those this scan has named
    on stderr: :meth:`listed` names each once however often it is called, and another scan names its own."""

    def __init__(self, root: Path, good: list[Path] | None = None, bad: list[tuple[Path, str]] | None = None) -> None:
        self.root = Path(root)
        if good is None or bad is None:
            good, bad = body2hands_takes(self.root)
        self.good, self.bad = good, bad
        self._reported: set[tuple[str, str]] = set()

    def listed(self) -> list[Path]:
        """The usable takes, the bad ones named on stderr (``skipped FILE: reason``) the first time; every candidate
        when none is usable, so that reading one names its file."""
        if not self.good:
            return body2hands_candidates(self.root)
        for f, why in self.bad:  # named where the takes are read (train, eval)
            if (str(f), why) not in self._reported:
                self._reported.add((str(f), why))
                print(f"skipped {f}: {why}", file=sys.stderr, flush=True)
        return self.good


def body2hands_dirs(p: Path) -> list[Path]:
    """The Body2Hands data folders at or under ``p`` (``p`` itself, ``<speaker>/train``,
    ``video_data/<speaker>/train``) that can be read: :meth:`Body2HandsScan.listed` of a new scan.

    A bad take (an empty, truncated or wrong-shaped ``.npy``, see :func:`body2hands_problem`) beside usable
    ones is left out and named on stderr (``skipped FILE: reason``), as the other dataset readers skip
    bad takes.  When no take is usable all of them are returned, so that reading them names the file
    (the dataset scan, :func:`b2h_robot.formats.datasets.body2hands.scan`, refuses such a root up front).
    """
    return Body2HandsScan(p).listed()


def refuse_without_usable_take(p: Path, good: list[Path], bad: list[tuple[Path, str]]) -> None:
    """ClipFormatError naming the first bad take when there are takes at ``p`` but none is usable."""
    if bad and not good:
        f, why = bad[0]
        raise ClipFormatError(f"{p}: no usable Body2Hands take ({len(bad)} skipped; first: {f}: {why})")


def read_body2hands_dir(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a Body2Hands data folder (e.g. ``video_data/<speaker>/train/``).

    Returns ``(arms_aa (N, 64, 6, 3), hands_aa (N, 64, 2, 16, 3))`` float32 canonical windows.  Use
    :func:`b2h_robot.skeleton.rotations.aa_to_6d` for network input.
    """
    path = Path(path)
    if path.is_file():
        path = path.parent
    bodies = _load(path / "full_bodies2.npy")
    hands = _load(path / "full_hands2.npy")
    problem = pair_problem(bodies.shape, hands.shape)
    if problem is not None:
        raise ClipFormatError(f"{path / problem[0]}: {problem[1]}")
    arms = arms_from_b2h(bodies, str(path / "full_bodies2.npy"))
    hand = hands_from_b2h(hands, str(path / "full_hands2.npy"))
    return arms.astype(np.float32), hand.astype(np.float32)
