"""A training checkpoint given where an ONNX model is expected (``eval``, ``run``, ``bench``, ``info`` --model
best.pt) is named as one, with the ``b2h-robot export`` command that makes the model, instead of onnxruntime's
``INVALID_PROTOBUF``; other files that are not models keep the plain message."""

from __future__ import annotations

import shlex

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="a training checkpoint needs the train extra (torch)")

from b2h_robot.cli.main import main  # noqa: E402


def _refused(capsys, argv: list[str]) -> str:
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err and "INVALID_PROTOBUF" not in err, err
    return err.strip().splitlines()[0]


def _commands(ckpt, corp, rec):
    clip = next(corp.rglob("*.npz"))
    return {
        "eval": ["eval", "--model", str(ckpt), "--data", str(corp)],
        "bench": ["bench", "--model", str(ckpt)],
        "info": ["info", "--model", str(ckpt)],
        "run": ["run", "--source", f"replay:{clip}?speed=0", "--sink", f"record:{rec}", "--model", str(ckpt)],
    }


def test_a_training_checkpoint_as_model_names_the_export_command(tiny_run, tmp_path, capsys):
    ckpt, corp = tiny_run
    export = f"b2h-robot export {ckpt} --out {ckpt.with_suffix('.onnx')}"
    for cmd, argv in _commands(ckpt, corp, tmp_path / "rec.npz").items():
        line = _refused(capsys, argv)
        assert line == (f"b2h-robot {cmd}: {ckpt}: a PyTorch training checkpoint (torch.save), not an ONNX model; "
                        f"export it to one first: {export}"), line
    assert not (tmp_path / "rec.npz").exists()
    # the command given works, and the model it writes is one eval takes
    words = shlex.split(export)
    assert main(words[1:]) == 0
    capsys.readouterr()
    assert main(["eval", "--model", str(ckpt.with_suffix(".onnx")), "--data", str(corp), "--lookahead", "off"]) == 0


def test_a_checkpoint_named_onnx_gets_another_output_name(tiny_run, tmp_path, capsys):
    ckpt, _ = tiny_run
    renamed = tmp_path / "model.onnx"
    renamed.write_bytes(ckpt.read_bytes())
    line = _refused(capsys, ["bench", "--model", str(renamed)])
    assert line.endswith(f"b2h-robot export {renamed} --out {tmp_path / 'model.exported.onnx'}"), line


def test_an_old_style_pickle_and_other_files_keep_their_messages(tmp_path, capsys):
    old = tmp_path / "old.pt"
    torch.save({"w": torch.zeros(2)}, old, _use_new_zipfile_serialization=False)
    line = _refused(capsys, ["info", "--model", str(old)])
    assert "a Python pickle (an old-style PyTorch checkpoint?), not an ONNX model; export it" in line, line
    npz = tmp_path / "clip.npz"  # a zip, but not torch.save's
    np.savez(npz, arms=np.zeros((3, 6, 3)))
    text = tmp_path / "notes.onnx"
    text.write_text("hello\n")
    for path in (npz, text):
        capsys.readouterr()
        assert main(["info", "--model", str(path)]) == 2
        err = capsys.readouterr().err
        assert f"{path}: not a loadable ONNX model (" in err and "checkpoint" not in err, err
