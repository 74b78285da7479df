"""``import-official`` refuses what would make a broken model (a frame rate out of range, NaN weights, an output path
that cannot be written, statistics that are not an .npz) and records the Body2Hands licence in the model it writes;
``info`` and ``bench`` open a model the same way; a truncated checkpoint is one line naming it."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="import-official needs the train extra (torch)")

from test_official_import import official_state_dict  # noqa: E402  (the checkpoint with the official layout)

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.formats.datasets.body2hands import INFO as BODY2HANDS  # noqa: E402


def _error_line(capsys, cmd: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("  (B2H_TRACEBACK")]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"b2h-robot {cmd}: "), err
    assert "[Errno" not in lines[0] or "not a PyTorch checkpoint" in lines[0], err
    return lines[0]


def _ckpt(sd: dict[str, np.ndarray]) -> dict:
    return {
        "epoch": 42,
        "state_dict": {k: torch.from_numpy(np.asarray(v, np.float32 if v.ndim else np.int64)) for k, v in sd.items()},
        "g_optimizer": {"state": {}, "param_groups": [{"lr": 1e-4}]},
    }


def _stats() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(1)
    return {
        "body_mean_X": rng.normal(0, 0.2, (1, 36, 1)),
        "body_std_X": np.full((1, 36, 1), 0.4),
        "body_mean_Y": rng.normal(0, 0.2, (1, 252, 1)),
        "body_std_Y": rng.uniform(0.05, 0.3, (1, 252, 1)),
    }


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("official_checks")
    sd = official_state_dict()
    torch.save(_ckpt(sd), d / "ck.pth")
    np.savez(d / "pre.npz", **_stats())
    return d, sd


@pytest.fixture(scope="module")
def imported(files, tmp_path_factory):
    """A model written by import-official, and what the command printed."""
    d, _ = files
    out = tmp_path_factory.mktemp("imported") / "off.onnx"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["import-official", str(d / "ck.pth"), "--preprocess", str(d / "pre.npz"), "--out", str(out)])
    assert rc == 0, err.getvalue()
    return out, err.getvalue()


def _import(d, *extra, ckpt="ck.pth", pre="pre.npz", out=None) -> int:
    out = out if out is not None else d / "x.onnx"
    return main(["import-official", str(d / ckpt), "--preprocess", str(d / pre), "--out", str(out), *extra])


# -- 1. --fps and the weights --------------------------------------------------------------------------------


@pytest.mark.parametrize("fps", ["0", "-1", "nan", "inf", "-inf", "0.5", "1e6"])
def test_fps_out_of_range_is_refused_before_anything_is_read(tmp_path, capsys, fps):
    # the checkpoint does not exist: the option is checked first
    rc = main(["import-official", str(tmp_path / "nope.pth"), "--preprocess", str(tmp_path / "nope.npz"),
               "--out", str(tmp_path / "x.onnx"), f"--fps={fps}"])
    assert rc == 2
    line = _error_line(capsys, "import-official")
    assert "--fps: value must be a plausible frame rate, 1 to 1000 fps, got " in line, line
    assert not (tmp_path / "x.onnx").exists()


def test_the_library_checks_fps_too(files, tmp_path):
    from b2h_robot.train.official import import_official

    d, _ = files
    for bad in (0.0, -1.0, float("nan"), float("inf"), 1e6):  # formats.clip.check_fps: the one frame-rate check
        with pytest.raises(ValueError, match="^import_official: fps must be a plausible frame rate, 1 to 1000 fps"):
            import_official(d / "ck.pth", d / "pre.npz", tmp_path / "x.onnx", fps=bad)
    for bad in (True, "25", None):
        with pytest.raises(ValueError, match="^import_official: fps must be a number, got "):
            import_official(d / "ck.pth", d / "pre.npz", tmp_path / "x.onnx", fps=bad)
    with pytest.raises(ValueError, match="fps must be"):
        import_official(d / "ck.pth", d / "pre.npz", tmp_path / "x.onnx", fps=0.0)
    assert not (tmp_path / "x.onnx").exists()


@pytest.mark.parametrize("key, value", [("conv6.1.weight", np.nan), ("decoder.9.bias", np.inf),
                                        ("skip5.3.running_mean", -np.inf)])
def test_a_checkpoint_with_non_finite_weights_is_refused_naming_the_tensor(files, tmp_path, capsys, key, value):
    d, sd = files
    bad = {k: np.array(v, copy=True) for k, v in sd.items()}
    bad[key].reshape(-1)[7] = value
    torch.save(_ckpt(bad), tmp_path / "bad.pth")
    rc = main(["import-official", str(tmp_path / "bad.pth"), "--preprocess", str(d / "pre.npz"),
               "--out", str(tmp_path / "new" / "models" / "x.onnx")])
    assert rc == 2
    line = _error_line(capsys, "import-official")
    assert f"{tmp_path / 'bad.pth'}: tensor {key!r}" in line and "1 non-finite value(s)" in line, line
    assert not (tmp_path / "new").exists()  # nor the folders --out named: a refused import leaves none behind


def test_the_first_bad_tensor_is_named_and_negative_variances_are_refused(files):
    from b2h_robot.train.official import check_finite_weights

    _, sd = files
    tensors = {k: torch.from_numpy(np.asarray(v, np.float32 if v.ndim else np.int64)) for k, v in sd.items()}
    check_finite_weights(tensors, "ck.pth")  # the good one passes
    first, second = list(tensors)[3], list(tensors)[10]
    for k in (second, first):
        tensors[k] = tensors[k].clone()
        tensors[k].reshape(-1)[0] = float("nan")
    with pytest.raises(ValueError, match=f"tensor '{first}'"):
        check_finite_weights(tensors, "ck.pth")
    good = {k: torch.from_numpy(np.asarray(v, np.float32 if v.ndim else np.int64)) for k, v in sd.items()}
    good["conv5.3.running_var"] = -good["conv5.3.running_var"]
    with pytest.raises(ValueError, match="'conv5.3.running_var' holds negative variances"):
        check_finite_weights(good, "ck.pth")


# -- 2. the licence of the training data ---------------------------------------------------------------------


def test_the_imported_model_records_the_body2hands_licence(imported, capsys):
    from b2h_robot.model import HandGenerator
    from b2h_robot.model import metadata as md

    out, printed = imported
    notice = "licence: this model was trained on non-commercial data (body2hands (CC BY-NC 4.0))"
    assert f"{out}: {notice}" in printed, printed  # printed on import, as export prints it
    training = HandGenerator(out).metadata[md.KEY_TRAINING_DATA]
    (rec,) = training["datasets"]
    assert rec["dataset"] == "body2hands" and rec["licence"] == BODY2HANDS.licence and rec["non_commercial"] is True
    assert "official Body2Hands checkpoint" in training["source"]

    assert main(["info", "--model", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"licence of the training data: body2hands: {BODY2HANDS.licence}" in text, text
    assert notice in text and "not recorded" not in text, text
    assert main(["info", "--json", "--model", str(out)]) == 0
    m = json.loads(capsys.readouterr().out)["models"][str(out)]
    assert m["non_commercial_notice"] and "CC BY-NC 4.0" in m["non_commercial_notice"]
    assert m["datasets"][0]["dataset"] == "body2hands"


# -- 3. and 5. the --preprocess and --out files --------------------------------------------------------------


def test_a_preprocess_file_that_is_not_an_npz_is_one_line_naming_it(files, tmp_path, capsys):
    d, _ = files
    text = tmp_path / "text.npz"
    text.write_text("body_mean_X = 0\n")
    objects = tmp_path / "objects.npz"
    np.savez(objects, **(_stats() | {"body_mean_X": np.array([{"a": 1}], dtype=object)}))
    folder = tmp_path / "corp"
    folder.mkdir()
    for path, why in [(text, "not an .npz archive"), (objects, "key 'body_mean_X'"), (folder, "is a folder")]:
        assert _import(d, pre=path, out=tmp_path / "x.onnx") == 2, path
        line = _error_line(capsys, "import-official")
        assert str(path) in line and why in line, line
        assert "pickled" not in line and "allow_pickle" not in line and "not found" not in line, line
    assert not (tmp_path / "x.onnx").exists()


def test_out_is_checked_before_the_checkpoint_is_read(tmp_path, capsys):
    afile = tmp_path / "afile.txt"
    afile.write_text("x")
    folder = tmp_path / "corp"
    folder.mkdir()
    for out, why in [(afile / "x.onnx", "cannot create the folder"), (folder, "is a folder")]:
        rc = main(["import-official", str(tmp_path / "nope.pth"), "--preprocess", str(tmp_path / "nope.npz"),
                   "--out", str(out)])
        assert rc == 2
        line = _error_line(capsys, "import-official")
        assert line.startswith("b2h-robot import-official: --out: ") and why in line, line
    assert afile.read_text() == "x" and not any(folder.iterdir())


# -- 4. a truncated checkpoint -------------------------------------------------------------------------------


def _half_checkpoint(tmp_path):
    torch.save({"state_dict": {"w": torch.randn(100, 250)}}, tmp_path / "whole.pt")
    data = (tmp_path / "whole.pt").read_bytes()
    half = tmp_path / "half.pt"
    half.write_bytes(data[: len(data) // 2])
    return half


def test_a_truncated_checkpoint_is_a_value_error_naming_it(tmp_path):
    from b2h_robot.train.torch_io import load_weights_only

    half = _half_checkpoint(tmp_path)  # torch's zip reader: a bare OSError [Errno 22] for this one
    with pytest.raises(ValueError, match=r"half\.pt: not a PyTorch checkpoint \(a damaged or truncated"):
        load_weights_only(half)
    legacy = tmp_path / "legacy.pt"  # the pre-zip format, cut short
    torch.save({"w": torch.randn(100, 250)}, legacy, _use_new_zipfile_serialization=False)
    legacy.write_bytes(legacy.read_bytes()[:20000])
    with pytest.raises(ValueError, match=r"legacy\.pt: not a PyTorch checkpoint \(a damaged or truncated file"):
        load_weights_only(legacy)


def test_an_os_error_from_torch_on_a_readable_file_names_it(tmp_path, monkeypatch):
    from b2h_robot.train.torch_io import load_weights_only

    f = tmp_path / "odd.pt"
    f.write_bytes(b"PK\x03\x04" + bytes(100))

    def fail(*a, **k):
        raise OSError(22, "Invalid argument")

    monkeypatch.setattr(torch, "load", fail)
    with pytest.raises(ValueError, match=r"odd\.pt: not a PyTorch checkpoint \(a damaged or truncated file: .*"
                                         r"Errno 22.*104 bytes"):
        load_weights_only(f)


@pytest.mark.parametrize("cmd", ["import-official", "export"])
def test_a_truncated_checkpoint_is_one_line_for_the_commands(files, tmp_path, capsys, cmd):
    d, _ = files
    half = _half_checkpoint(tmp_path)
    extra = ["--preprocess", str(d / "pre.npz")] if cmd == "import-official" else []
    assert main([cmd, str(half), "--out", str(tmp_path / "x.onnx"), *extra]) == 2
    line = _error_line(capsys, cmd)
    assert f"{half}: not a PyTorch checkpoint (a damaged or truncated" in line, line
    assert not (tmp_path / "x.onnx").exists()


# -- 6. and 7. info and bench --------------------------------------------------------------------------------


def _not_a_generator(path) -> None:
    import onnx
    from onnx import TensorProto, helper

    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "lin",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], ir_version=8), str(path))


def test_info_opens_a_model_as_bench_does(tmp_path, capsys):
    garbage = tmp_path / "afile.txt"
    garbage.write_text("not a model\n")
    lin = tmp_path / "lin.onnx"
    _not_a_generator(lin)
    folder = tmp_path / "corp"
    folder.mkdir()
    cases = [(garbage, "not a loadable ONNX model"), (lin, "not a b2h-robot generator"),
             (folder, "a folder, expected an ONNX model file")]
    for path, why in cases:
        lines = {}
        for cmd in ("info", "bench"):
            assert main([cmd, "--model", str(path)]) == 2, (cmd, path)
            lines[cmd] = _error_line(capsys, cmd).split(": ", 1)[1]
            assert str(path) in lines[cmd] and why in lines[cmd], lines
            assert "training data not recorded" not in lines[cmd] and "not found" not in lines[cmd], lines
        assert lines["info"] == lines["bench"]  # one message, from one helper
    assert main(["info", "--model", str(tmp_path / "nope.onnx")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_bench_checks_its_options_first(tmp_path, capsys):
    afile = tmp_path / "afile.txt"
    afile.write_text("x")
    for argv, words in [
        (["bench", "--runs", "0"], "--runs must be >= 1, got 0"),
        (["bench", "--warmup", "-1"], "--warmup must be >= 0, got -1"),
        (["bench", "--variants", "--variants-dir", str(afile)], f"--variants-dir {afile}: a file, expected a folder"),
        (["bench", "--variants-dir", str(afile)], f"--variants-dir {afile}: only with --variants"),
        (["bench", "--variants", "--variants-dir", str(afile / "sub")], "--variants-dir: cannot create the folder"),
    ]:
        argv = [*argv, "--model", str(tmp_path / "nope.onnx")]  # the options are checked before the model
        assert main(argv) == 2, argv
        line = _error_line(capsys, "bench")
        assert words in line, (argv, line)
    assert afile.read_text() == "x"


def test_a_checkpoint_whose_state_dict_is_not_a_dict_or_is_ours_is_one_line(files, tmp_path, capsys):
    """A .pth whose 'state_dict' is not a dict was an AttributeError traceback (exit 1); a b2h-robot train checkpoint
    given by mistake is named as one, with the command that converts it."""
    import torch

    d, _ = files
    odd = tmp_path / "odd.pth"
    torch.save({"state_dict": 5, "epoch": 1}, odd)
    ours = tmp_path / "ours.pt"
    torch.save({"format": 1, "epoch": 1, "generator": {}, "g_optimizer": {}, "config": {}}, ours)
    for ck, why in [(odd, "'state_dict' is a int, expected a dict of tensors (the Body2Hands release)"),
                    (ours, "a b2h-robot train checkpoint, not the official Body2Hands one: convert it with "
                           f"b2h-robot export {ours} --out MODEL.onnx")]:
        rc = main(["import-official", str(ck), "--preprocess", str(d / "pre.npz"), "--out", str(tmp_path / "x.onnx")])
        line = _error_line(capsys, "import-official")
        assert rc == 2 and line == f"b2h-robot import-official: {ck}: {why}", line
    assert not (tmp_path / "x.onnx").exists()
