"""Convert the official Body2Hands checkpoint to the b2h-robot ONNX form.

The release (``ours_wb_arm2wh_checkpoint.pth`` + ``ours_wb_arm2wh_preprocess_core.npz``) is a
``torch.save`` of ``{"epoch", "state_dict", "g_optimizer"}`` whose ``state_dict`` is the public
generator (:class:`~b2h_robot.train.nets.Generator` has the same key layout); input 36 = the 6 arm
joints x 6D, output 252 = 42 Adam joints x 6D (left wrist, right wrist, 20 left and 20 right finger
joints); the ``.npz`` holds ``body_mean_X``/``body_std_X`` (1, 36, 1) and ``body_mean_Y``/``body_std_Y``
(1, 252, 1).  The public code upsamples the raw bottleneck (``bottleneck_path=False``).

The exported graph wraps the network so that it speaks our layout:

    canonical arms 6D -> rotation matrices -> Adam convention -> standardise -> network
    -> un-standardise -> Adam 6D -> Gram-Schmidt -> the 32 Adam joints we keep (2 wrists + 2 x 15)
    -> canonical convention -> 6D (B, 64, 192)

The joint mapping and the rotation convention are those of the Body2Hands data reader,
:mod:`b2h_robot.formats.body2hands` (``ADAM_HAND_INDEX``: Adam finger joints 1..3 -> our
``<finger>1..3``, the fingertip joint dropped; ``ADAM_TRANSPOSE``: ``R_canonical = R_adam^T``), so
that a model trained by ``b2h-robot train`` on the release and this converted checkpoint agree.
The real checkpoint was not available to this project: the converter is tested on a checkpoint
built with exactly the official key layout and shapes, not on the released weights.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from b2h_robot.formats.body2hands import ADAM_HAND_INDEX, ADAM_TRANSPOSE, N_ADAM_HAND_JOINTS
from b2h_robot.formats.clip import check_fps, read_npz
from b2h_robot.train.export import export_onnx
from b2h_robot.train.nets import OFFICIAL_IMAGE_DIM, Generator, GeneratorConfig
from b2h_robot.train.torch_io import load_weights_only

OFFICIAL_IN_DIM = 36
OFFICIAL_OUT_DIM = N_ADAM_HAND_JOINTS * 6  # 252
PREPROCESS_KEYS = ("body_mean_X", "body_std_X", "body_mean_Y", "body_std_Y")
#: how the official generator's training data is recorded in the imported model's ``b2h.training_data``
OFFICIAL_SPLIT = ("the authors' training split of the Body2Hands release (the official checkpoint; "
                  "not trained or re-split by b2h-robot)")


def official_training_data_record() -> dict[str, Any]:
    """The dataset record (:class:`~b2h_robot.formats.datasets.DatasetInfo` + split) of the data the official
    generator was trained on: the Body2Hands release, whose licence (CC BY-NC 4.0) travels with the model."""
    from b2h_robot.formats.datasets.body2hands import INFO

    return INFO.to_dict() | {"split": OFFICIAL_SPLIT}


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return torch.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], dim=-1)


def sixd_to_matrix_torch(d6: torch.Tensor) -> torch.Tensor:
    """``(..., 6)`` -> ``(..., 3, 3)`` by Gram-Schmidt (columns), as ``skeleton.rotations.sixd_to_matrix``."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / torch.clamp(torch.sqrt((a1 * a1).sum(-1, keepdim=True)), min=1e-8)
    a2p = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2p / torch.clamp(torch.sqrt((a2p * a2p).sum(-1, keepdim=True)), min=1e-8)
    return torch.stack([b1, b2, _cross(b1, b2)], dim=-1)


def matrix_to_sixd_torch(m: torch.Tensor) -> torch.Tensor:
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def _convention(m: torch.Tensor) -> torch.Tensor:
    """Canonical <-> Adam rotation convention (its own inverse)."""
    return m.transpose(-1, -2) if ADAM_TRANSPOSE else m


class OfficialAdapter(nn.Module):
    """Canonical 6D arms ``(B, T, 36)`` -> canonical 6D hands ``(B, T, 192)`` through the official net."""

    def __init__(self, generator: Generator, stats: dict[str, np.ndarray]) -> None:
        super().__init__()
        self.generator = generator
        self.register_buffer("mean_x", torch.as_tensor(stats["body_mean_X"], dtype=torch.float32).reshape(-1))
        self.register_buffer("std_x", torch.as_tensor(stats["body_std_X"], dtype=torch.float32).reshape(-1))
        self.register_buffer("mean_y", torch.as_tensor(stats["body_mean_Y"], dtype=torch.float32).reshape(-1))
        self.register_buffer("std_y", torch.as_tensor(stats["body_std_Y"], dtype=torch.float32).reshape(-1))
        self.register_buffer("hand_index", torch.as_tensor(ADAM_HAND_INDEX.reshape(-1), dtype=torch.long))

    def forward(self, arms_6d: torch.Tensor, image: torch.Tensor | None = None) -> torch.Tensor:
        b, t, _ = arms_6d.shape
        arms = _convention(sixd_to_matrix_torch(arms_6d.reshape(b, t, 6, 6)))
        x = matrix_to_sixd_torch(arms).reshape(b, t, OFFICIAL_IN_DIM)
        x = ((x - self.mean_x) / self.std_x).permute(0, 2, 1)
        y = self.generator(x, image).permute(0, 2, 1) * self.std_y + self.mean_y  # (B, T, 252)
        y = y.reshape(b, t, N_ADAM_HAND_JOINTS, 6)[:, :, self.hand_index]  # (B, T, 32, 6)
        hands = _convention(sixd_to_matrix_torch(y))
        return matrix_to_sixd_torch(hands).reshape(b, t, -1)


def _check_shape(name: str, arr: Any, want: tuple[int, ...], where: str) -> None:
    if tuple(arr.shape) != want:
        raise ValueError(f"{where}: {name} has shape {tuple(arr.shape)}, expected {want}")


def load_official_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """The generator ``state_dict`` of an official checkpoint (``weights_only`` loading)."""
    path = Path(path)
    ck = load_weights_only(path)  # weights-only; a file that is not a checkpoint: one line naming it
    if isinstance(ck, dict) and "format" in ck and "generator" in ck and "g_optimizer" in ck:
        raise ValueError(f"{path}: a b2h-robot train checkpoint, not the official Body2Hands one: convert it with "
                         f"b2h-robot export {path} --out MODEL.onnx")
    if isinstance(ck, dict) and "state_dict" in ck:
        sd = ck["state_dict"]
        if not isinstance(sd, dict):
            raise ValueError(f"{path}: 'state_dict' is a {type(sd).__name__}, expected a dict of tensors (the "
                             "Body2Hands release)")
    elif isinstance(ck, dict) and all(isinstance(v, torch.Tensor) for v in ck.values()):
        sd = ck  # a bare state_dict
    else:
        keys = sorted(ck)[:8] if isinstance(ck, dict) else type(ck).__name__
        raise ValueError(f"{path}: expected a dict with 'state_dict' (the Body2Hands release), got {keys}")
    return {k.removeprefix("module."): v for k, v in sd.items()}


def check_finite_weights(sd: dict[str, torch.Tensor], where: str) -> None:
    """Refuse a state_dict with a NaN or inf in any tensor (naming the first, in key order) or a negative
    batch-norm ``running_var`` (the network's output would be NaN for every input)."""
    for name, t in sd.items():
        if not isinstance(t, torch.Tensor):
            raise ValueError(f"{where}: state_dict entry {name!r} is a {type(t).__name__}, not a tensor")
        if not (t.is_floating_point() or t.is_complex()):
            continue
        bad = ~torch.isfinite(t)
        if bool(bad.any()):
            n = int(bad.sum())
            raise ValueError(f"{where}: tensor {name!r} {tuple(t.shape)} holds {n} non-finite value(s) (NaN or inf) of "
                             f"{t.numel()}: a damaged checkpoint; nothing written")
        if name.endswith("running_var") and bool((t < 0).any()):
            raise ValueError(f"{where}: tensor {name!r} holds negative variances (min {float(t.min()):g}): "
                             "a damaged checkpoint; nothing written")


def config_from_state_dict(sd: dict[str, torch.Tensor], where: str) -> GeneratorConfig:
    if "encoder.1.weight" not in sd or "decoder.9.weight" not in sd:
        raise ValueError(f"{where}: not a Body2Hands generator state_dict (no 'encoder.1.weight'/'decoder.9.weight')")
    size, in_dim, _ = sd["encoder.1.weight"].shape
    out_dim = sd["decoder.9.weight"].shape[0]
    if in_dim != OFFICIAL_IN_DIM:
        raise ValueError(f"{where}: encoder.1.weight takes {in_dim} inputs, expected {OFFICIAL_IN_DIM} (arm2wh)")
    if out_dim != OFFICIAL_OUT_DIM:
        raise ValueError(f"{where}: decoder.9.weight gives {out_dim} outputs, expected {OFFICIAL_OUT_DIM} (42 x 6D)")
    image_dim = 0
    if "image_resnet_postprocess.1.weight" in sd:
        image_dim = int(sd["image_resnet_postprocess.1.weight"].shape[1])
        if image_dim != OFFICIAL_IMAGE_DIM:
            raise ValueError(f"{where}: image features of size {image_dim}, expected {OFFICIAL_IMAGE_DIM}")
    return GeneratorConfig(in_dim=in_dim, out_dim=out_dim, size=int(size), image_dim=image_dim, bottleneck_path=False,
                           upsample="transposed")


def load_preprocess(path: str | Path) -> dict[str, np.ndarray]:
    """The four statistics of ``*_preprocess_core.npz`` (checked: keys, shapes, finite, std > 0); errors name the
    file (:func:`~b2h_robot.formats.clip.read_npz`: a file that is not an .npz, or holds Python objects)."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"preprocess file {path}: is a folder, expected the *_preprocess_core.npz file")
    if not path.is_file():
        raise FileNotFoundError(f"preprocess file {path} not found")
    z = read_npz(path, "Body2Hands preprocess .npz")
    missing = [k for k in PREPROCESS_KEYS if k not in z]
    if missing:
        raise ValueError(f"{path}: missing {missing} (found {sorted(z)})")
    stats = {}
    for k in PREPROCESS_KEYS:
        if z[k].dtype.kind not in "biuf":
            raise ValueError(f"{path}: {k} holds {z[k].dtype} values, expected numbers")
        stats[k] = np.asarray(z[k], dtype=np.float64)
    dims = (OFFICIAL_IN_DIM, OFFICIAL_IN_DIM, OFFICIAL_OUT_DIM, OFFICIAL_OUT_DIM)
    for k, n in zip(PREPROCESS_KEYS, dims, strict=True):
        _check_shape(k, stats[k], (1, n, 1), str(path))
        if not np.all(np.isfinite(stats[k])):
            raise ValueError(f"{path}: {k} holds non-finite values")
    for k in ("body_std_X", "body_std_Y"):
        if np.any(stats[k] <= 0):
            raise ValueError(f"{path}: {k} has values <= 0")
    return stats


def build_official_model(ckpt: str | Path, preprocess: str | Path) -> OfficialAdapter:
    sd = load_official_state_dict(ckpt)
    cfg = config_from_state_dict(sd, str(ckpt))
    check_finite_weights(sd, str(ckpt))
    gen = Generator(cfg)
    result = gen.load_state_dict(sd, strict=False)
    if result.missing_keys or result.unexpected_keys:
        raise ValueError(
            f"{ckpt}: state_dict does not match the Body2Hands generator: missing {result.missing_keys[:6]}, "
            f"unexpected {result.unexpected_keys[:6]}"
        )
    model = OfficialAdapter(gen, load_preprocess(preprocess)).eval()
    _check_finite_output(model, str(ckpt))
    return model


def _check_finite_output(model: OfficialAdapter, where: str) -> None:
    """One window of arms at rest through the converted network must give finite hands (finite weights can still
    overflow)."""
    cfg = model.generator.config
    rest = torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]).repeat(1, 64, OFFICIAL_IN_DIM // 6)
    image = torch.zeros(1, 64, cfg.image_dim) if cfg.image_dim else None
    with torch.inference_mode():
        y = model(rest, image)
    if not bool(torch.isfinite(y).all()):
        raise ValueError(f"{where}: the network gives non-finite hands (NaN or inf) for arms at rest: a damaged "
                         "checkpoint; nothing written")


def import_official(ckpt: str | Path, preprocess: str | Path, out: str | Path, *, fps: float = 30.0) -> Path:
    """Convert the official checkpoint + statistics to ONNX at ``out``, ``fps`` checked first
    (:func:`~b2h_robot.formats.clip.check_fps`, before the checkpoint is read): :func:`write_official_onnx`.

    The model's ``b2h.training_data`` records the Body2Hands release (CC BY-NC 4.0, non-commercial) as its training
    data, so that ``info``/``eval`` print its licence; :func:`export_onnx` prints the non-commercial notice once."""
    return write_official_onnx(ckpt, preprocess, out, fps=check_fps(fps, "import_official", "fps"))


def write_official_onnx(ckpt: str | Path, preprocess: str | Path, out: str | Path, *, fps: float) -> Path:
    """:func:`import_official` once ``fps`` has been checked (``b2h-robot import-official`` checks its ``--fps``
    with the other options, so the value is checked once on each path)."""
    model = build_official_model(ckpt, preprocess)
    cfg = model.generator.config
    training_data = {
        "source": "official Body2Hands checkpoint (Ng et al., CVPR 2021), converted by b2h-robot import-official",
        "checkpoint": Path(ckpt).name,
        "preprocess": Path(preprocess).name,
        "skeleton": "Adam 42 joints mapped to canonical 2 x 16 by b2h_robot.formats.body2hands.ADAM_HAND_INDEX",
        "adam_transpose": ADAM_TRANSPOSE,
        "datasets": [official_training_data_record()],
    }
    path = export_onnx(
        model,
        out,
        in_dim=OFFICIAL_IN_DIM,
        image_dim=cfg.image_dim,
        fps=fps,
        window_frames=64,
        training_data=training_data,
        config=cfg.to_dict() | {"adapter": "OfficialAdapter"},
    )
    return path
