"""QA findings on ``export``, ``import-official`` and ``bench``: output paths that must be ONNX files and never one of
the command's inputs, ``--scores-only`` that merges into (and checks) the model it updates, an ONNX model given where
a checkpoint is expected, and ``bench --variants`` that leaves nothing behind."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from b2h_robot.cli.main import main

torch = pytest.importorskip("torch", reason="export and import-official need the train extra (torch)")

from test_official_import_checks import _error_line  # noqa: E402  (one message checker for export's refusals)

SMALL_MODEL = Path(__file__).resolve().parents[1] / "models" / "b2h_small.onnx"
needs_model = pytest.mark.skipif(not SMALL_MODEL.is_file(), reason=f"{SMALL_MODEL} not found")


# -- 1. import-official --out ---------------------------------------------------------------------------------


def test_import_official_out_must_be_onnx_and_not_an_input(tmp_path, capsys):
    ck, pre = tmp_path / "off2.pth", tmp_path / "pre2.npz"
    ck.write_bytes(b"checkpoint bytes")  # never read: the output path is checked first
    pre.write_bytes(b"statistics bytes")
    cases = [
        (ck, "is the checkpoint"),
        (pre, "is --preprocess"),
        (tmp_path / "i1.txt", "not an .onnx file name"),
        (tmp_path / "model.onnx.bak", "not an .onnx file name"),
    ]
    for out, words in cases:
        argv = ["import-official", str(ck), "--preprocess", str(pre), "--out", str(out)]
        assert main(argv) == 2, out
        line = _error_line(capsys, "import-official")
        assert "--out" in line and str(out) in line and words in line, line
    assert ck.read_bytes() == b"checkpoint bytes" and pre.read_bytes() == b"statistics bytes"
    assert not (tmp_path / "i1.txt").exists()
    # an .onnx name of any case that is the checkpoint itself (a link to it) is refused too
    onnx_link = tmp_path / "ck.ONNX"
    os.symlink(ck, onnx_link)
    assert main(["import-official", str(ck), "--preprocess", str(pre), "--out", str(onnx_link)]) == 2
    assert "is the checkpoint" in _error_line(capsys, "import-official")
    assert ck.read_bytes() == b"checkpoint bytes"


# -- 2. export --out ------------------------------------------------------------------------------------------


def test_export_out_must_be_onnx_and_not_an_input(tmp_path, capsys):
    model = tmp_path / "m4.onnx"
    model.write_bytes(b"model bytes")  # never read: --out is checked first
    ck = tmp_path / "best.pt"
    ck.write_bytes(b"checkpoint bytes")
    victim = tmp_path / "victim.npz"
    victim.write_bytes(b"clip bytes")
    clips_onnx = tmp_path / "clips.onnx"  # an input with an .onnx name is still an input
    clips_onnx.write_bytes(b"clip bytes")
    ev = tmp_path / "ev.json"
    ev.write_text("{}")
    cases = [
        ([str(model), "--fp16-weights", "--out", str(victim)], "not an .onnx file name"),
        ([str(model), "--ood-data", str(victim), "--out", str(victim)], "is --ood-data"),
        ([str(model), "--ood-data", str(tmp_path / "x.npz"), str(clips_onnx), "--out", str(clips_onnx)],
         "is --ood-data"),
        ([str(model), "--scores-only", "--scores", str(ev), "--out", str(tmp_path / "x.txt")],
         "not an .onnx file name"),
        ([str(model), "--scores-only", "--scores", str(ev), "--out", str(ev)], "is --scores"),
        ([str(model), "--fp16-weights", "--out", str(model)], "is the model"),
        ([str(model), "--stream-window", "32", "--out", str(tmp_path / "." / "m4.onnx")], "is the model"),
        ([str(ck), "--out", str(ck)], "is the checkpoint"),
        ([str(ck), "--out", str(tmp_path / "b2h.ONNX.npz")], "not an .onnx file name"),
    ]
    for argv, words in cases:
        assert main(["export", *argv]) == 2, argv
        line = _error_line(capsys, "export")
        assert "--out" in line and words in line, (argv, line)
    assert model.read_bytes() == b"model bytes" and ck.read_bytes() == b"checkpoint bytes"
    assert victim.read_bytes() == b"clip bytes" and clips_onnx.read_bytes() == b"clip bytes"
    assert ev.read_text() == "{}" and not (tmp_path / "x.txt").exists()


# -- 3. --scores-only merges ----------------------------------------------------------------------------------


def _eval_json(**over) -> dict:
    d = {"model_mm": 21.5, "median_mm": 25.0, "frames": 900, "clips": [], "model": "m.onnx", "data": ["clips/"],
         "metric": "mean 42-keypoint error", "targets": {"planned": {"model_mm": 5.0}}}
    return d | over


@needs_model
def test_scores_only_keeps_the_scores_already_in_the_model(tmp_path, capsys):
    from b2h_robot.model import HandGenerator

    model = Path(shutil.copy(SMALL_MODEL, tmp_path / "m.onnx"))
    before = HandGenerator(model).metadata["b2h.eval"]
    assert {"heldout_procedural", "real_clips"} <= set(before)
    (tmp_path / "ev.json").write_text(json.dumps(_eval_json(label="qa")))
    assert main(["export", "--scores-only", str(model), "--scores", str(tmp_path / "ev.json")]) == 0
    err = capsys.readouterr().err
    assert "replaced" not in err, err
    after = HandGenerator(model).metadata["b2h.eval"]
    assert set(after) == set(before) | {"qa"}
    assert all(after[k] == before[k] for k in before)
    assert after["qa"]["model_mm"] == 21.5 and after["qa"]["targets"] == {"planned": {"model_mm": 5.0}}
    # a label given again replaces that entry only, and says so; an explicit --out naming the model is in place
    (tmp_path / "real_clips.json").write_text(json.dumps(_eval_json(model_mm=9.5)))
    argv = ["export", "--scores-only", str(model), "--scores", str(tmp_path / "real_clips.json"), "--out", str(model)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "replaced for 'real_clips'" in err and "2 other entries kept" in err, err
    again = HandGenerator(model).metadata["b2h.eval"]
    assert set(again) == set(after) and again["real_clips"]["model_mm"] == 9.5
    assert again["heldout_procedural"] == before["heldout_procedural"] and again["qa"] == after["qa"]


# -- 4. --scores-only (and the other ONNX operations) on a file that is not a b2h-robot model --------------------


def _not_a_generator(path: Path) -> None:
    import onnx
    from onnx import TensorProto, helper

    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "lin",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], ir_version=8), str(path))


@needs_model
def test_onnx_operations_refuse_a_file_that_is_not_a_b2h_model(tmp_path, capsys):
    import numpy as np

    text = tmp_path / "g.onnx"
    text.write_text("hello\n")
    empty = tmp_path / "e.onnx"
    empty.write_bytes(b"")
    cut = tmp_path / "t.onnx"
    cut.write_bytes(SMALL_MODEL.read_bytes()[:300_000])
    clip = tmp_path / "clip.npz"
    np.savez(clip, arms=np.zeros((3, 6, 3)))
    lin = tmp_path / "lin.onnx"
    _not_a_generator(lin)
    ev = tmp_path / "ev.json"
    ev.write_text(json.dumps(_eval_json(label="qa")))
    cases = [(text, "not a loadable ONNX model"), (empty, "not a loadable ONNX model"),
             (cut, "not a loadable ONNX model"), (clip, "not a loadable ONNX model"),
             (lin, "not a b2h-robot generator"), (tmp_path / "nope.onnx", "no such file")]
    out = tmp_path / "out.onnx"
    for path, words in cases:
        before = path.read_bytes() if path.exists() else None
        for extra in (["--scores-only", "--scores", str(ev)], ["--scores-only", "--scores", str(ev), "--out", str(out)],
                      ["--fp16-weights", "--out", str(out)], ["--stream-window", "32", "--out", str(out)]):
            if path == clip and "--scores-only" not in extra:
                continue  # not an .onnx name: a checkpoint to export (finding 5's tests)
            assert main(["export", str(path), *extra]) == 2, (path, extra)
            line = _error_line(capsys, "export")
            assert str(path) in line and words in line, (path, extra, line)
            assert not out.exists(), (path, extra)
            assert (path.read_bytes() if path.exists() else None) == before, (path, extra)


# -- 5. an ONNX model where a checkpoint is expected --------------------------------------------------------------


@needs_model
def test_an_onnx_model_without_an_operation_names_the_options_that_take_one(tmp_path, capsys):
    model = Path(shutil.copy(SMALL_MODEL, tmp_path / "m.onnx"))
    renamed = Path(shutil.copy(SMALL_MODEL, tmp_path / "m.bin"))  # an ONNX model by its bytes, whatever its name
    ev = tmp_path / "ev.json"
    ev.write_text(json.dumps(_eval_json(label="qa")))
    out = tmp_path / "x.onnx"
    for argv in ([str(model), "--out", str(out)], [str(model)], [str(renamed), "--out", str(out)],
                 [str(model.with_suffix(".ONNX")), "--out", str(out)]):
        if argv[0].endswith(".ONNX"):
            shutil.copy(SMALL_MODEL, argv[0])
        assert main(["export", *argv]) == 2, argv
        line = _error_line(capsys, "export")
        assert f"{argv[0]}: an ONNX model, not a training checkpoint" in line, line
        for option in ("--scores-only", "--ood-data", "--fp16-weights", "--stream-window"):
            assert option in line, line
        assert "not a PyTorch checkpoint" not in line, line
    assert main(["export", str(model), "--scores", str(ev), "--out", str(out)]) == 2
    assert "--scores needs --scores-only" in _error_line(capsys, "export")
    assert main(["export", str(model), "--fp16-weights"]) == 2
    assert "--fp16-weights on the ONNX model" in _error_line(capsys, "export")
    assert not out.exists() and model.read_bytes() == SMALL_MODEL.read_bytes()
    # the renamed model still takes the ONNX operations
    assert main(["export", str(renamed), "--scores-only", "--scores", str(ev), "--out", str(out)]) == 0
    capsys.readouterr()
    assert out.is_file()


# -- 6. bench --variants and the help texts -----------------------------------------------------------------------


@needs_model
def test_bench_variants_leave_no_temporary_folder_and_report_every_variant(tmp_path, capsys, monkeypatch):
    import logging
    import tempfile

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    handlers = list(logging.getLogger().handlers)
    argv = ["bench", "--model", str(SMALL_MODEL), "--variants", "--runs", "3", "--warmup", "1", "--no-torch", "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    d = json.loads(captured.out)
    assert "WARNING:root" not in captured.err and "pre-processing" not in captured.err, captured.err
    assert logging.getLogger().handlers == handlers
    assert list(scratch.iterdir()) == []  # the temporary variants are gone, and no path points at them
    assert not any(k.endswith("_path") for k in d) and "removed at the end" in d["variants_note"]
    assert d["variants_dir"] is None and d["window_frames"] == 64 and d["stream_window_frames"] == 32
    for name in ("fp32", "fp16_weights", "int8_dynamic"):  # each timed, or skipped with its reason
        assert f"onnxruntime_{name}" in d or d.get(f"{name}_skipped"), (name, d)
    assert d["onnxruntime_int8_dynamic"]["runs"] == 3  # quantisable: the 2D-conv weights folded to initialisers
    kept = tmp_path / "vd"
    assert main([*argv[:-1], "--variants-dir", str(kept), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["variants_dir"] == str(kept) and "variants_note" not in d
    assert Path(d["int8_dynamic_path"]).is_file() and Path(d["fp32_path"]).parent == kept


@needs_model
def test_bench_records_a_skipped_int8_variant(tmp_path, capsys, monkeypatch):
    import onnxruntime.quantization as q

    def fail(*a, **k):
        raise RuntimeError("Expected /model/x/Conv_w2d\nto be an initializer")

    monkeypatch.setattr(q, "quantize_dynamic", fail)
    argv = ["bench", "--model", str(SMALL_MODEL), "--variants", "--variants-dir", str(tmp_path / "vd"), "--runs", "2",
            "--warmup", "0", "--no-torch"]
    assert main([*argv, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["int8_dynamic_skipped"] == "Expected /model/x/Conv_w2d to be an initializer"
    assert "onnxruntime_int8_dynamic" not in d and "onnxruntime_fp16_weights" in d
    assert main(argv) == 0
    assert "variant int8_dynamic skipped: Expected" in capsys.readouterr().out


def test_export_and_bench_help_describe_the_shipped_models(capsys):
    from b2h_robot.cli import bench, export

    assert "(B, 64, 36)" not in export.DESCRIPTION
    assert "bonedirs-v1" in export.DESCRIPTION and "32 frames" in export.DESCRIPTION
    assert "64-frame window on" not in bench.HELP and "full trained window" in bench.HELP
    assert "stream_window_frames" in bench.DESCRIPTION and "removed at the end" in bench.DESCRIPTION


def test_scores_only_refuses_the_options_it_would_ignore(tmp_path, capsys):
    """export --scores-only with --fp16-weights / --stream-window / --ood-data wrote the scores and silently did
    nothing else."""
    import shutil

    from b2h_robot.cli.main import main as cli_main

    model = shutil.copy(SMALL_MODEL, tmp_path / "m.onnx")
    before = Path(model).read_bytes()
    scores = tmp_path / "s.json"
    scores.write_text('{"label": "x", "model_mm": 1.0}')
    for extra, named in ((["--fp16-weights"], "--fp16-weights"), (["--stream-window", "32"], "--stream-window"),
                         (["--ood-data", str(tmp_path)], "--ood-data")):  # fmt: skip
        assert cli_main(["export", str(model), "--scores-only", "--scores", str(scores), *extra]) == 2
        err = capsys.readouterr().err
        assert f"--scores-only writes the scores and nothing else: {named} would be ignored" in err, err
    assert Path(model).read_bytes() == before
