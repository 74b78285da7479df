"""The generator runtime: an exported Body2Hands model on onnxruntime (numpy only, never torch).

``HandGenerator(path=None)`` loads ``models/b2h_default.onnx`` (found through
:func:`b2h_robot.resources.resource_dir`), a shipped model by name (``"small"``: ``models/b2h_small.onnx``)
or the given file, checks its metadata (format, joint layout
version, fps, window length) and runs it on one intra-op thread unless told otherwise.  Rotations
go through :mod:`b2h_robot.skeleton.rotations` only.

The out-of-distribution prior (:mod:`b2h_robot.model.ood`): when the model file carries ``b2h.ood``
statistics, :meth:`HandGenerator.predict_long` eases its hands toward the relaxed pose
(:func:`b2h_robot.skeleton.anatomy.relaxed_hands`) as the input windows leave the training
distribution (``ood_prior=False`` turns it off); :meth:`HandGenerator.predict_frames_ood` gives the
streaming node each window's unfamiliarity.  Without the statistics the prior is off
(:attr:`HandGenerator.ood_status` says why, and it is logged once).
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.model import metadata as md
from b2h_robot.model.ood import OodStats, ease_hands, note_prior_off
from b2h_robot.resources import resource_dir
from b2h_robot.skeleton import arm_input
from b2h_robot.skeleton.anatomy import relaxed_hands
from b2h_robot.skeleton.joints import N_ARM, N_HAND
from b2h_robot.skeleton.rotations import finite_sixd_to_quat, sixd_to_aa, sixd_to_quat

DEFAULT_MODEL_NAME = "b2h_default.onnx"
#: the models shipped in models/ (docs/model-card.md), by the names a model path may also be given as
SHIPPED_MODELS = {"default": DEFAULT_MODEL_NAME, "small": "b2h_small.onnx"}
OUT_DIM = 2 * N_HAND * 6  # 192


def default_model_path() -> Path:
    """Path of the shipped default model."""
    return _shipped(DEFAULT_MODEL_NAME)


def _shipped(file_name: str) -> Path:
    p = resource_dir("models") / file_name
    if not p.is_file():
        raise FileNotFoundError(f"the shipped model {p} is missing; is the installation complete?")
    return p


def model_path(spec: str | Path | None) -> Path:
    """The model file a user names: None -> the shipped default; the name of a shipped model
    (``default``, ``small``: :data:`SHIPPED_MODELS`) -> its file, unless a file of that name exists; else the path.
    An empty or blank name is a ValueError (``Path("")`` would be the current folder)."""
    if spec is None:
        return default_model_path()
    if isinstance(spec, str) and not spec.strip():
        raise ValueError(f"model {spec!r}: an empty path names no model; give an ONNX file or a shipped model "
                         f"({', '.join(SHIPPED_MODELS)}), or leave the option out for the default")
    if str(spec) in SHIPPED_MODELS and not Path(spec).exists():
        return _shipped(SHIPPED_MODELS[str(spec)])
    return Path(spec)


def max_threads() -> int:
    """The most onnxruntime intra-op threads a generator may run (and training threads): the CPUs this process may
    run on, ``len(os.sched_getaffinity(0))`` (a container's or a board's CPU set can be fewer than the machine's
    ``os.cpu_count()``), or ``os.cpu_count()`` where the OS has no affinity call (macOS, Windows).  More threads
    than CPUs only compete for them (and a mistyped 100000 would have onnxruntime create them all)."""
    affinity = getattr(os, "sched_getaffinity", None)
    if affinity is not None:
        return len(affinity(0)) or 1
    return os.cpu_count() or 1


def _finite(x: np.ndarray, name: str, what: str = "input") -> None:
    if not np.isfinite(x).all():
        bad = int(np.count_nonzero(~np.isfinite(x)))
        raise ValueError(f"{name}: {bad} non-finite value(s) (NaN or inf) in {what} of shape {x.shape}")


def open_generator(spec: str | Path | None, option: str = "--model", **kw):
    """The :class:`~b2h_robot.model.HandGenerator` a user names with ``option`` (a path, a shipped model's name;
    None: the shipped default), as ``bench`` and ``info`` open it: :class:`HandGenerator`'s own one-line errors
    (a folder, a missing file, a file onnxruntime cannot load, an ONNX model that is not a b2h-robot generator),
    a missing file's named by the option and the spelling the user gave."""
    if not model_path(spec).exists():
        names = ", ".join(SHIPPED_MODELS)
        raise FileNotFoundError(f"{option} {spec}: no such file (a path, or a shipped model: {names})")
    return HandGenerator(spec, **kw)


def _torch_checkpoint_hint(path: Path) -> str | None:
    """The message for a file that onnxruntime cannot load because it is a PyTorch checkpoint (``torch.save``'s zip
    archive, whose first entry is ``<name>/data.pkl``, or an old-style pickle), e.g. ``b2h-robot train``'s
    ``best.pt``: what it is and the export command; None for any other file."""
    try:
        with open(path, "rb") as f:
            head = f.read(256)
    except OSError:
        return None
    if head.startswith(b"PK\x03\x04") and b"data.pkl" in head:
        kind = "a PyTorch training checkpoint (torch.save)"
    elif head.startswith(b"\x80"):
        kind = "a Python pickle (an old-style PyTorch checkpoint?)"
    else:
        return None
    onnx = path.with_name(path.stem + (".exported.onnx" if path.suffix.lower() == ".onnx" else ".onnx"))
    return f"{path}: {kind}, not an ONNX model; export it to one first: b2h-robot export {path} --out {onnx}"


class HandGenerator:
    """Body2Hands generator on onnxruntime.

    Attributes: ``path``, ``window_frames`` (64), ``fps`` (30.0), ``image_dim`` (0 for a body-only
    model), ``metadata`` (the decoded ONNX metadata: training data, eval scores, layout ...).
    """

    def __init__(self, path: str | Path | None = None, *, intra_op_threads: int = 1) -> None:
        import onnxruntime as ort

        self.path = model_path(path)
        if self.path.is_dir():
            raise IsADirectoryError(f"generator model {self.path}: a folder, expected an ONNX model file")
        if not self.path.is_file():
            names = ", ".join(SHIPPED_MODELS)
            raise FileNotFoundError(f"generator model {self.path} not found (a path, or a shipped model: {names})")
        cpus = max_threads()
        if (isinstance(intra_op_threads, bool) or not isinstance(intra_op_threads, (int, np.integer))
                or not 0 <= intra_op_threads <= cpus):  # fmt: skip
            raise ValueError(f"intra_op_threads must be an integer in [0, {cpus}] (0 = onnxruntime default; at most "
                             f"this machine's CPU count), got {intra_op_threads!r}")  # fmt: skip
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = intra_op_threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        try:
            self._session = ort.InferenceSession(str(self.path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            checkpoint = _torch_checkpoint_hint(self.path)
            if checkpoint:
                raise ValueError(checkpoint) from None
            why = " ".join(str(e).split())  # onnxruntime's messages can span lines; an error here is one line
            raise ValueError(f"{self.path}: not a loadable ONNX model ({why})") from None
        raw = self._session.get_modelmeta().custom_metadata_map
        self.metadata: dict[str, Any] = md.decode_metadata(dict(raw), str(self.path))
        self.fps: float = self.metadata[md.KEY_FPS]
        self.window_frames: int = self.metadata[md.KEY_WINDOW]
        #: the metadata's window; ``window_frames`` is the window this instance runs (:meth:`with_window`)
        self.trained_window_frames: int = self.window_frames
        #: the window the metadata recommends for streaming (``b2h.stream_window_frames``), else the trained one
        self.stream_window_frames: int = self.metadata.get(md.KEY_STREAM_WINDOW, self.window_frames)
        self.image_dim: int = self.metadata[md.KEY_IMAGE_DIM]
        #: the arm input representation the model was trained on (``skeleton.arm_input``)
        self.arm_input: str = self.metadata[md.KEY_ARM_INPUT]
        self.in_dim: int = arm_input.input_dim(self.arm_input)
        inputs = {i.name: i for i in self._session.get_inputs()}
        names = set(inputs)
        t_dim = inputs[md.INPUT_NAME].shape[1] if md.INPUT_NAME in inputs else None
        #: the graph runs other window lengths (:meth:`with_window`)
        self.dynamic_time: bool = not isinstance(t_dim, int)
        #: the graph can compute only its last n output frames (input ``out_frames``: a streaming copy)
        self.crops_output: bool = md.OUT_FRAMES_NAME in names
        fixed_but_shorter = not self.dynamic_time and self.stream_window_frames != self.window_frames
        if md.KEY_STREAM_WINDOW in self.metadata and fixed_but_shorter:
            raise ValueError(f"{self.path}: metadata {md.KEY_STREAM_WINDOW!r} = {self.stream_window_frames} but the "
                             f"graph's time axis is fixed at {t_dim} frames")  # fmt: skip
        if md.INPUT_NAME not in names:
            raise ValueError(f"{self.path}: the graph has no input {md.INPUT_NAME!r} (inputs: {sorted(names)})")
        if (self.image_dim > 0) != (md.IMAGE_INPUT_NAME in names):
            raise ValueError(f"{self.path}: metadata image_dim={self.image_dim} disagrees with graph inputs {names}")
        self.ood: OodStats | None = None
        if md.KEY_OOD in self.metadata:
            self.ood = OodStats.from_dict(self.metadata[md.KEY_OOD], str(self.path))
            (inp,) = [i for i in self._session.get_inputs() if i.name == md.INPUT_NAME]
            c = inp.shape[-1]
            if isinstance(c, int) and c != self.ood.channels:
                raise ValueError(f"{self.path}: b2h.ood has {self.ood.channels} channels, the graph input {c}")
            self.ood_status = (
                f"on: fitted on {self.ood.n_fit} training windows, easing from distance {self.ood.d_start:.3g} "
                f"to {self.ood.d_full:.3g} ({self.ood.calibration})"
            )
        else:
            self.ood_status = f"off: the model has no {md.KEY_OOD} statistics (exported before them, or imported)"

    def with_window(self, window_frames: int) -> HandGenerator:
        """This model running windows of ``window_frames`` frames (the same session; the streaming window).

        Needs a graph with a dynamic time axis (:func:`b2h_robot.train.export.dynamic_time_copy`); the length
        is a multiple of 4 (the network downsamples twice by 2) and at most the trained window.
        """
        w = int(window_frames)
        if w == self.window_frames:
            return self
        if w <= 0 or w % 4 or w > self.trained_window_frames:
            raise ValueError(f"window_frames must be a positive multiple of 4 up to the trained window "
                             f"{self.trained_window_frames}, got {window_frames!r}")  # fmt: skip
        if not self.dynamic_time:
            raise ValueError(f"{self.path}: the graph's time axis is fixed at {self.trained_window_frames} frames, "
                             f"so it cannot run {w}-frame windows; re-export it with a dynamic time axis "
                             "(b2h_robot.train.export.dynamic_time_copy) or use its full window")  # fmt: skip
        g = copy.copy(self)
        g.window_frames = w
        return g

    # -- raw 6D interface -------------------------------------------------------------------------

    def predict_6d(
        self, x: np.ndarray, image_features: np.ndarray | None = None, *, last_frames: int | None = None
    ) -> np.ndarray:
        """``x (B, window, in_dim)`` float32 network input (:meth:`network_input`) -> ``(B, window, 192)`` 6D hands.

        ``image_features (B, window, image_dim)`` only for a "body + image" model.  ``last_frames = n``:
        only the last n output frames ``(B, n, 192)``, computed as such when the graph can (:attr:`crops_output`).
        """
        x = np.asarray(x, dtype=np.float32)
        w = self.window_frames
        if x.ndim != 3 or x.shape[1:] != (w, self.in_dim) or x.shape[0] < 1:
            raise ValueError(
                f"network input: expected shape (B, {w}, {self.in_dim}) ({self.arm_input}) with B >= 1, got {x.shape}"
            )
        _finite(x, "network input")
        feeds = {md.INPUT_NAME: x}
        if self.image_dim > 0:
            if image_features is None:
                raise ValueError(f"image_features: this model needs (B, {w}, {self.image_dim}) features, got None")
            f = np.asarray(image_features, dtype=np.float32)
            if f.shape != (x.shape[0], w, self.image_dim):
                raise ValueError(f"image_features: expected shape {(x.shape[0], w, self.image_dim)}, got {f.shape}")
            _finite(f, "image_features")
            feeds[md.IMAGE_INPUT_NAME] = f
        elif image_features is not None:
            raise ValueError("image_features: this model is body-only (image_dim 0) and takes no image features")
        n = w if last_frames is None else int(last_frames)
        if not 1 <= n <= w:
            raise ValueError(f"last_frames must be in [1, {w}], got {last_frames!r}")
        return self._run(feeds, n)

    def _run(self, feeds: dict[str, np.ndarray], n: int) -> np.ndarray:
        """The session on checked ``feeds``: the last ``n`` output frames ``(B, n, 192)``, 1 <= n <= window.

        The output is checked: a model that fails to run, or gives another shape or non-finite values, raises
        ``ValueError`` naming the model file and its output."""
        w = self.window_frames
        if self.crops_output:
            feeds[md.OUT_FRAMES_NAME] = np.array([n], dtype=np.int64)
        try:
            (y,) = self._session.run([md.OUTPUT_NAME], feeds)
        except Exception as e:  # onnxruntime raises its own exception types
            if not type(e).__module__.startswith("onnxruntime"):
                raise
            raise ValueError(f"{self.path}: the model failed to run ({e})") from None
        frames = n if self.crops_output else w
        expected = (feeds[md.INPUT_NAME].shape[0], frames, OUT_DIM)
        if not isinstance(y, np.ndarray) or y.shape != expected:
            got = getattr(y, "shape", type(y).__name__)
            raise ValueError(f"{self.path}: model output {md.OUTPUT_NAME!r}: expected shape {expected} (B, frames, "
                             f"2 hands x {N_HAND} joints x 6D), got {got}")  # fmt: skip
        _finite(y, f"{self.path}: model output {md.OUTPUT_NAME!r}", "output")
        return y if frames == n else y[:, w - n :]

    # -- axis-angle interface ---------------------------------------------------------------------

    def network_input(self, arms_aa: np.ndarray, name: str = "arms_aa") -> np.ndarray:
        """Canonical arms ``(T, 6, 3)`` axis-angle -> network input ``(T, in_dim)`` of this model's representation."""
        arms = np.asarray(arms_aa, dtype=np.float64)
        if arms.ndim != 3 or arms.shape[1:] != (N_ARM, 3):
            raise ValueError(f"{name}: expected shape (T, {N_ARM}, 3) axis-angle, got {arms.shape}")
        _finite(arms, name)
        return arm_input.arms_to_input(arms, self.arm_input)

    @staticmethod
    def _hands_from_6d(y: np.ndarray) -> np.ndarray:
        return sixd_to_aa(y.reshape(y.shape[0], 2, N_HAND, 6)).astype(np.float32)

    @staticmethod
    def network_output_quat(y: np.ndarray) -> np.ndarray:
        """The network's output frames ``(T, 192)`` (6D) -> hands ``(T, 2, 16, 4)`` unit quaternions, float64."""
        return sixd_to_quat(y.reshape(y.shape[0], 2, N_HAND, 6))

    def predict(self, arms_aa: np.ndarray, image_features: np.ndarray | None = None) -> np.ndarray:
        """One window: ``arms_aa (window, 6, 3)`` -> hands ``(window, 2, 16, 3)`` axis-angle."""
        arms = np.asarray(arms_aa)
        if arms.shape[:1] != (self.window_frames,):
            raise ValueError(
                f"arms_aa: expected shape ({self.window_frames}, {N_ARM}, 3), got {arms.shape}; "
                "use predict_long for other lengths"
            )
        x = self.network_input(arms)
        img = None if image_features is None else np.asarray(image_features)[None]
        return self._hands_from_6d(self.predict_6d(x[None], img)[0])

    def predict_frames(
        self, arms_aa: np.ndarray, frames: slice | np.ndarray, image_features: np.ndarray | None = None
    ) -> np.ndarray:
        """``predict(arms_aa)[frames]``, converting only those output frames out of 6D (the streaming node's path).

        ``frames``: a slice or index array into the window -> hands ``(n, 2, 16, 3)`` axis-angle.
        """
        x = self._window_input(arms_aa, frames)
        img = None if image_features is None else np.asarray(image_features)[None]
        return self._hands_from_6d(self.predict_6d(x[None], img)[0][frames])

    def _window_input(self, arms_aa: np.ndarray, frames: slice | np.ndarray) -> np.ndarray:
        """The network input ``(window, C)`` of one window, after checking ``frames`` selects some of it."""
        arms = np.asarray(arms_aa)
        if arms.shape[:1] != (self.window_frames,):
            raise ValueError(f"arms_aa: expected shape ({self.window_frames}, {N_ARM}, 3), got {arms.shape}")
        try:
            idx = np.arange(self.window_frames)[frames]
        except IndexError:
            raise ValueError(f"frames: {frames!r} is not a selection of the {self.window_frames} frames") from None
        if np.ndim(idx) != 1 or len(idx) == 0:
            raise ValueError(f"frames: expected a non-empty slice or index array, got {frames!r}")
        return self.network_input(arms)

    def predict_frames_ood(
        self, arms_aa: np.ndarray, frames: slice | np.ndarray, *, ood_from: int = 0
    ) -> tuple[np.ndarray, float | None]:
        """:meth:`predict_frames` (body-only) and the window's unfamiliarity in [0, 1] (None without ``b2h.ood``).

        The hands are the model's own; the caller eases them (the streaming node smooths the
        unfamiliarity over time first).  The network input is converted once for both.
        ``ood_from``: the first frame of real input (a warming-up window repeats its first frame
        before it, which is no motion the model was trained on): the unfamiliarity is judged on
        the frames from there on, and is None when fewer than half a window remain.
        """
        x = self._window_input(arms_aa, frames)[None]
        hands = self._hands_from_6d(self.predict_6d(x)[0][frames])
        u = None
        if self.ood is not None and self.window_frames - ood_from >= self.window_frames // 2:
            u = float(self.ood.unfamiliarity(x[:, max(0, ood_from) :])[0])
        return hands, u

    def predict_window_quat(
        self,
        arms_aa: np.ndarray,
        frames: slice,
        *,
        ood_from: int | None = None,
        account: Callable[[str, float], None] | None = None,
        quats: bool = False,
    ) -> tuple[np.ndarray, float | None]:
        """The streaming node's window: :meth:`predict_frames` as unit quaternions ``(n, 2, 16, 4)`` float64.

        ``frames`` a slice ending at the window's end: only those frames leave the network (computed as
        such when the graph can, :attr:`crops_output`).  With ``ood_from`` (see :meth:`predict_frames_ood`)
        also the window's unfamiliarity (None without ``b2h.ood``).  ``account(stage, cpu_s)``, if given, is
        told the thread CPU time of each part (``b2h-robot run --profile``).  With ``quats=True`` the arms
        come as unit quaternions ``(W, 6, 4)`` (x, y, z, w; the node's resampled window) and go to the
        network input without an axis-angle step (the same network input to float32 rounding).
        """
        arms = np.asarray(arms_aa)
        hands_q, us = self._windows_quat(arms[None], frames, None if ood_from is None else [ood_from], account,
                                         quats, "arms_aa", arms.shape)  # fmt: skip
        return hands_q[0], (None if us is None else us[0])

    def predict_windows_quat(
        self,
        arms_q: np.ndarray,
        frames: slice,
        *,
        ood_from: Sequence[int] | None = None,
        account: Callable[[str, float], None] | None = None,
    ) -> tuple[np.ndarray, list[float | None] | None]:
        """:meth:`predict_window_quat` of B windows of unit quaternions ``(B, W, 6, 4)`` in one network call:
        hands ``(B, n, 2, 16, 4)`` and one unfamiliarity per window (``ood_from``: one start per window).  The
        streaming node's speculative windows (``[stream] speculate``) run two windows per call this way; each
        window's hands are those :meth:`predict_window_quat` gives it, to float32 arithmetic (a batch of two sums in
        another order: 2e-5 on the quaternions, tested)."""
        arms = np.asarray(arms_q)
        if arms.ndim != 4 or arms.shape[0] < 1:
            w = self.window_frames
            raise ValueError(f"arms_q: expected shape (B, {w}, {N_ARM}, 4) with B >= 1, got {arms.shape}")
        if ood_from is not None and len(ood_from) != arms.shape[0]:
            raise ValueError(f"ood_from: expected one start per window ({arms.shape[0]}), got {len(ood_from)}")
        return self._windows_quat(arms, frames, ood_from, account, True, "arms_q", arms.shape[1:])

    def _windows_quat(self, arms: np.ndarray, frames: slice, ood_from: Sequence[int] | None,
                      account: Callable[[str, float], None] | None, quats: bool, name: str,
                      shown: tuple) -> tuple[np.ndarray, list[float | None] | None]:  # fmt: skip
        """The checks of _window_input, network_input and predict_6d once, in their order and words, on windows
        ``arms (B, T, 6, 3 or 4)``; then the unchecked conversions (the same values in fewer numpy calls).
        ``shown``: the shape the caller's error messages name for one window."""
        clock = time.thread_time if account is not None else None
        c0 = clock() if clock else 0.0
        w = self.window_frames
        if not isinstance(frames, slice):
            raise TypeError(f"frames: expected a slice of the {w} window frames, got {frames!r}")
        if self.image_dim > 0:  # predict_6d's error: the streaming node has no image features
            raise ValueError(f"image_features: this model needs (B, {w}, {self.image_dim}) features, got None")
        d = 4 if quats else 3
        if arms.shape[1:2] != (w,):
            raise ValueError(f"{name}: expected shape ({w}, {N_ARM}, {d}), got {shown}")
        start, stop, step = frames.indices(w)
        if len(range(start, stop, step)) == 0:
            raise ValueError(f"frames: expected a non-empty slice or index array, got {frames!r}")
        arms = np.asarray(arms, dtype=np.float64)
        if arms.ndim != 4 or arms.shape[2:] != (N_ARM, d):
            what = "unit quaternions" if quats else "axis-angle"
            raise ValueError(f"{name}: expected shape (T, {N_ARM}, {d}) {what}, got {shown}")
        _finite(arms, name)
        # finite arms give finite unit bone directions: predict_6d's checks of x hold by construction
        b = arms.shape[0]
        flat = arms.reshape(b * w, N_ARM, d)
        if quats:
            dev = float(np.abs(np.add.reduce(flat * flat, axis=-1) - 1.0).max())
            if dev > 1e-6:
                raise ValueError(f"{name}: expected unit quaternions, a squared norm is off by {dev:.3g}")
            x = arm_input.finite_arm_quats_to_input(flat, self.arm_input)
        else:
            x = arm_input.finite_arms_to_input(flat, self.arm_input)
        x = x.reshape(b, w, x.shape[-1])
        c1 = clock() if clock else 0.0
        if stop == w and step == 1:
            y = self._run({md.INPUT_NAME: x}, stop - start)
        else:
            y = self._run({md.INPUT_NAME: x}, w)[:, frames]
        c2 = clock() if clock else 0.0
        n = y.shape[1]
        # _run checked the output's shape and that it is finite
        hands_q = finite_sixd_to_quat(y.reshape(b * n, 2, N_HAND, 6)).reshape(b, n, 2, N_HAND, 4)
        c3 = clock() if clock else 0.0
        us = None
        if ood_from is not None:
            us = [self._window_ood(x[i], int(f)) for i, f in enumerate(ood_from)]
        if clock is not None:
            account("model input (arms -> network input)", c1 - c0)
            account("model (network)", c2 - c1)
            account("model output (6D -> quaternions)", c3 - c2)
            if ood_from is not None:
                account("model input unfamiliarity (OOD prior)", clock() - c3)
        return hands_q, us

    def _window_ood(self, x: np.ndarray, ood_from: int) -> float | None:
        """The unfamiliarity of one window's network input ``x (W, C)`` from frame ``ood_from`` on (None without
        ``b2h.ood`` or with less than half a window of real input)."""
        w = self.window_frames
        if self.ood is None or w - ood_from < w // 2:
            return None
        xo = x[max(0, ood_from) :]
        if xo.shape[1] == self.ood.channels:
            return self.ood.finite_window_unfamiliarity(xo)
        return float(self.ood.unfamiliarity(xo[None])[0])  # the public call's error

    def graph_io(self) -> dict:
        """The ONNX graph as stored: its inputs and outputs as ``(name, shape)`` pairs and its metadata keys."""
        sess = self._session
        return {
            "inputs": [(i.name, i.shape) for i in sess.get_inputs()],
            "outputs": [(o.name, o.shape) for o in sess.get_outputs()],
            "metadata_keys": sorted(sess.get_modelmeta().custom_metadata_map),
        }

    def window_unfamiliarity(self, x: np.ndarray) -> np.ndarray | None:
        """Unfamiliarity ``(B,)`` of network-input windows ``x (B, window, C)``; None without ``b2h.ood``."""
        return None if self.ood is None else self.ood.unfamiliarity(x)

    def predict_long(
        self,
        arms_aa: np.ndarray,
        *,
        hop_frames: int | None = None,
        batch: int = 32,
        image_features: np.ndarray | None = None,
        ood_prior: bool = True,
    ) -> np.ndarray:
        """Any length: ``arms_aa (T, 6, 3)`` -> ``(T, 2, 16, 3)``.

        The full-context (planned) mode: overlapping windows every ``hop_frames`` (default half a
        window), blended in 6D with Hann weights, then orthonormalised.  Sequences shorter than a
        window are padded by repeating their last frame.  ``image_features (T, image_dim)``: the
        per-frame features of a "body + image" model (cut into the same windows).

        ``ood_prior`` (default on; needs ``b2h.ood`` in the model): each window's unfamiliarity is
        blended per frame with the same Hann weights, and every frame's hands are slerped toward
        the relaxed pose by it (:meth:`frame_unfamiliarity` gives those per-frame weights).
        """
        hands, u = self._predict_long(arms_aa, hop_frames, batch, image_features, ood_prior)
        if u is None:
            return hands
        return ease_hands(hands, relaxed_hands(), u).astype(np.float32)

    def frame_unfamiliarity(self, arms_aa: np.ndarray, *, hop_frames: int | None = None) -> np.ndarray | None:
        """Per-frame unfamiliarity ``(T,)`` as :meth:`predict_long` applies it (None without ``b2h.ood``)."""
        if self.ood is None:
            return None
        x, starts, weight, t = self._long_input(self.network_input(arms_aa), hop_frames)
        return self._blend_unfamiliarity(x, starts, weight, t)

    def _long_input(self, x: np.ndarray, hop_frames: int | None) -> tuple[np.ndarray, list[int], np.ndarray, int]:
        t = x.shape[0]
        if t == 0:
            raise ValueError("arms_aa: empty sequence (0 frames)")
        w = self.window_frames
        hop = w // 2 if hop_frames is None else int(hop_frames)
        if not 1 <= hop <= w:
            raise ValueError(f"hop_frames must be in [1, {w}], got {hop_frames}")
        if t < w:
            x = np.concatenate([x, np.repeat(x[-1:], w - t, axis=0)])
        n = x.shape[0]
        starts = list(range(0, n - w + 1, hop))
        if starts[-1] != n - w:
            starts.append(n - w)
        weight = np.sin(np.pi * (np.arange(w) + 0.5) / w) ** 2
        return x, starts, weight, t

    def _blend_unfamiliarity(self, x: np.ndarray, starts: list[int], weight: np.ndarray, t: int) -> np.ndarray:
        assert self.ood is not None
        w = self.window_frames
        if t < w:  # one window padded by its last frame: judge the real frames only
            return np.full(t, float(self.ood.unfamiliarity(x[None, :t])[0]) if t >= 2 else 0.0)
        u_win = self.ood.unfamiliarity(np.stack([x[s : s + w] for s in starts]))
        acc = np.zeros(x.shape[0])
        wsum = np.zeros(x.shape[0])
        for s, u in zip(starts, u_win, strict=True):
            acc[s : s + w] += weight * u
            wsum[s : s + w] += weight
        return np.clip(acc[:t] / wsum[:t], 0.0, 1.0)

    def _predict_long(
        self,
        arms_aa: np.ndarray,
        hop_frames: int | None,
        batch: int,
        image_features: np.ndarray | None,
        ood_prior: bool,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        x0 = self.network_input(arms_aa)
        x, starts, weight, t = self._long_input(x0, hop_frames)
        feats = None
        if image_features is not None:
            feats = np.asarray(image_features, dtype=np.float32)
            if feats.shape != (t, self.image_dim):
                raise ValueError(f"image_features: expected shape ({t}, {self.image_dim}), got {feats.shape}")
            w = self.window_frames
            if t < w:
                feats = np.concatenate([feats, np.repeat(feats[-1:], w - t, axis=0)])
        w = self.window_frames
        n = x.shape[0]
        acc = np.zeros((n, OUT_DIM))
        wsum = np.zeros((n, 1))
        for i in range(0, len(starts), batch):
            chunk = starts[i : i + batch]
            f = None if feats is None else np.stack([feats[s : s + w] for s in chunk])
            y = self.predict_6d(np.stack([x[s : s + w] for s in chunk]), f)
            for s, yy in zip(chunk, y, strict=True):
                acc[s : s + w] += weight[:, None] * yy
                wsum[s : s + w] += weight[:, None]
        hands = self._hands_from_6d(acc[:t] / wsum[:t])
        if not ood_prior:
            return hands, None
        if self.ood is None:
            note_prior_off(str(self.path), self.ood_status)
            return hands, None
        return hands, self._blend_unfamiliarity(x, starts, weight, t)

    def __repr__(self) -> str:
        return f"HandGenerator({str(self.path)!r}, window_frames={self.window_frames}, fps={self.fps})"
