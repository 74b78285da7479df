"""``export`` and ``import-official`` on input files that are not what they should be: one line naming the file and
what it is, exit 2, no traceback; a checkpoint is only ever read with ``weights_only`` loading."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.cli.main import main

torch = pytest.importorskip("torch", reason="export and import-official need the train extra (torch)")

SMALL_MODEL = Path(__file__).resolve().parents[1] / "models" / "b2h_small.onnx"


class NotAllowed:  # a class weights-only loading does not rebuild
    pass


def _one_error_line(capsys, cmd: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and "Please file an issue" not in err and "weights_only=False" not in err, err
    assert "inline_container" not in err and "enforce fail" not in err, err
    first, *rest = err.strip().splitlines()
    assert first.startswith(f"b2h-robot {cmd}: "), err
    assert all(line.startswith("  (B2H_TRACEBACK") for line in rest), err  # the message itself is one line
    return first


def _bad_checkpoints(tmp_path) -> list[tuple[Path, str]]:
    text = tmp_path / "fake.pt"
    text.write_text("hello, I am not a checkpoint\n")
    npz = tmp_path / "good.npz"
    np.savez(npz, arms=np.zeros((3, 6, 3)))
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    torch.save({"state_dict": {"w": torch.zeros(2)}}, tmp_path / "whole.pt")
    data = (tmp_path / "whole.pt").read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])
    objects = tmp_path / "objects.pt"
    torch.save({"state_dict": {}, "obj": NotAllowed()}, objects)
    return [
        (text, "a text file, starting 'hello, I am not a checkpoint'"),
        (npz, "a zip archive of arms.npy without torch.save's data.pkl"),
        (empty, "the file is empty"),
        (cut, "a damaged or truncated zip archive"),
        (objects, "it refers to test_export_inputs.NotAllowed; the safe loading used here, weights_only=True"),
    ]


@pytest.mark.parametrize("cmd", ["export", "import-official"])
def test_a_file_that_is_not_a_checkpoint_is_one_line_naming_it(tmp_path, capsys, cmd):
    pre = tmp_path / "pre.npz"
    np.savez(pre, body_mean_X=np.zeros((1, 36, 1)))
    for path, why in _bad_checkpoints(tmp_path):
        extra = ["--preprocess", str(pre)] if cmd == "import-official" else []
        assert main([cmd, str(path), "--out", str(tmp_path / "x.onnx"), *extra]) == 2, path
        line = _one_error_line(capsys, cmd)
        assert f"{path}: not a PyTorch checkpoint (" in line and why in line, line
    assert not (tmp_path / "x.onnx").exists()


def test_weights_only_loading_never_runs_the_files_code(tmp_path):
    from b2h_robot.train.torch_io import load_weights_only

    ran = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (ran,))

    torch.save({"x": Payload()}, tmp_path / "evil.pt")
    with pytest.raises(ValueError, match=r"evil.pt: not a PyTorch checkpoint .*weights_only=True"):
        load_weights_only(tmp_path / "evil.pt")
    assert not ran.exists()
    torch.save({"a": torch.ones(2)}, tmp_path / "ok.pt")  # a real checkpoint still loads
    assert torch.equal(load_weights_only(tmp_path / "ok.pt")["a"], torch.ones(2))
    with pytest.raises(FileNotFoundError, match="not found"):
        load_weights_only(tmp_path / "nope.pt")
    with pytest.raises(IsADirectoryError, match="is a folder"):
        load_weights_only(tmp_path)


def _eval_json(**over) -> dict:
    """What `b2h-robot eval --json` writes, cut to its required keys (b2h_robot.cli.export.EVAL_JSON_KEYS)."""
    d = {"model_mm": 21.5, "median_mm": 25.0, "frames": 900, "n_clips": 1, "clips": [], "model": "m.onnx",
         "data": ["clips/"], "metric": "mean 42-keypoint error", "model_vs_median_ratio": 0.86}
    d.update(over)
    return {k: v for k, v in d.items() if v is not None}


def test_scores_files_must_be_eval_json(tmp_path, capsys):
    model = tmp_path / "m.onnx"
    model.write_bytes(b"never read: the scores are checked first")
    toml = tmp_path / "cfg.toml"
    toml.write_text("[node]\nrate_hz = 30\n")
    other = tmp_path / "sc.json"
    other.write_text('{"a": 1}')
    listed = tmp_path / "list.json"
    listed.write_text("[1, 2]")
    wrong_type = tmp_path / "wrong.json"
    wrong_type.write_text(json.dumps(_eval_json(frames="900")))
    no_median = tmp_path / "nomedian.json"
    no_median.write_text(json.dumps(_eval_json(median_mm=None)))
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00")
    cases = [
        (toml, "not JSON (line 1 column 2"),
        (other, "no key 'model_mm'"),
        (listed, "a JSON list, not an object"),
        (wrong_type, "key 'frames' must be an integer, got \"900\""),
        (no_median, "no key 'median_mm'"),
        (binary, "not JSON (not UTF-8 text)"),
        (tmp_path / "missing.json", "cannot read it"),
    ]
    for path, words in cases:
        assert main(["export", "--scores-only", str(model), "--scores", str(path)]) == 2, path
        line = _one_error_line(capsys, "export")
        assert f"--scores {path}: " in line and words in line, line
    assert model.read_bytes() == b"never read: the scores are checked first"
    assert main(["export", "--scores-only", str(model)]) == 2
    assert "--scores-only needs --scores" in _one_error_line(capsys, "export")


def test_two_scores_files_of_the_same_name_are_refused(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        (tmp_path / d / "heldout.json").write_text(json.dumps(_eval_json()))
    argv = ["export", "--scores-only", str(tmp_path / "m.onnx"), "--scores", str(tmp_path / "a" / "heldout.json"),
            "--scores", str(tmp_path / "b" / "heldout.json")]
    assert main(argv) == 2
    line = _one_error_line(capsys, "export")
    assert "'heldout'" in line and str(tmp_path / "a" / "heldout.json") in line, line


@pytest.mark.skipif(not SMALL_MODEL.is_file(), reason=f"{SMALL_MODEL} not found")
def test_an_eval_json_is_written_into_the_model(tmp_path, capsys):
    from b2h_robot.model import HandGenerator

    model = shutil.copy(SMALL_MODEL, tmp_path / "m.onnx")
    (tmp_path / "heldout.json").write_text(json.dumps(_eval_json(label="real", extra_key="dropped")))
    assert main(["export", "--scores-only", str(model), "--scores", str(tmp_path / "heldout.json")]) == 0
    scores = HandGenerator(model).metadata["b2h.eval"]
    assert "real" in scores and scores["real"]["model_mm"] == 21.5 and scores["real"]["frames"] == 900
    assert scores["real"]["model_vs_median_ratio"] == 0.86 and "extra_key" not in scores["real"]
