"""Training, export, info and eval on datasets in their official layouts: the split and the licences
travel from the dataset reader to the run folder, the checkpoint, the ONNX metadata and the reports;
the memory-mapped path gives the windows and statistics of the in-memory path."""

from __future__ import annotations

import json

import dataset_trees as trees
import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.evaluate.dataset import make_windows, standardisation  # noqa: E402
from b2h_robot.formats.datasets import detect_dataset  # noqa: E402
from b2h_robot.train.data_sources import read_dataset_split  # noqa: E402
from b2h_robot.train.mmap_data import DatasetMmap  # noqa: E402

TINY = ["--epochs", "1", "--size", "16", "--batch-size", "4", "--threads", "1", "--dropout", "0.0"]


def test_beat2_run_records_split_and_licences_from_run_folder_to_onnx_info_and_eval(tmp_path, capsys):
    root = tmp_path / "beat_english_v2.0.0"
    types = trees.write_beat2(root)
    out, model = tmp_path / "run", tmp_path / "m.onnx"
    assert main(["train", "--data", str(root), "--out", str(out), *TINY, "--export", str(model)]) == 0
    err = capsys.readouterr().err
    assert "data: beat2 (train 4, val 4, test 3 takes; 0 skipped; split: official:" in err
    notice = "licence: this model was trained on non-commercial data (beat2 (CC BY-NC 4.0)); it may be used for " \
             "non-commercial purposes only"
    assert err.count(notice) == 1 and f"{model}: {notice}" in err  # the export says so once, naming the file

    rec = json.loads((out / "split.json").read_text())["datasets"][0]
    assert rec["dataset"] == "beat2" and rec["non_commercial"] is True
    for part in ("train", "val", "test"):
        assert set(rec["parts"][part]["takes"]) == {t for t, v in types.items() if v == part}
    ck = torch.load(out / "best.pt", weights_only=True)
    assert ck["data"]["datasets"][0]["parts"] == rec["parts"]
    assert ck["data"]["datasets"][0]["licence"] == rec["licence"]

    meta = {p.key: p.value for p in onnx.load(str(model)).metadata_props}
    td = json.loads(meta["b2h.training_data"])
    assert td["datasets"][0]["dataset"] == "beat2" and td["datasets"][0]["split"] == rec["split"]
    assert td["datasets"][0]["parts"]["test"]["takes"] == rec["parts"]["test"]["takes"]

    assert main(["info", "--model", str(model)]) == 0
    text = capsys.readouterr().out
    assert f"licence of the training data: beat2: {rec['licence']}" in text and notice in text
    assert f"trained on beat2 ({rec['layout']}), split: {rec['split']}" in text

    assert main(["eval", "--model", str(model), "--data", str(root), "--json"]) == 0
    cap = capsys.readouterr()
    report = json.loads(cap.out)
    assert report["dataset_part"] == "test" and len(report["clips"]) == 3
    assert report["training_data_licence"] == [f"beat2: {rec['licence']}"]
    assert "licence of its training data: beat2" in cap.err


def test_mmap_dataset_gives_the_windows_and_statistics_of_the_in_memory_path(tmp_path, capsys):
    trees.write_amass(tmp_path / "amass")
    ds = detect_dataset(tmp_path / "amass")
    split = read_dataset_split(ds, fps=30.0, seed=0)
    x, y, _ = make_windows(split.train)
    stats = standardisation(x, y)
    corpus = DatasetMmap.open_datasets([ds], cache_dir=tmp_path / "cache", fps=30.0, seed=0)
    assert corpus.split.sources[0]["parts"] == split.sources[0]["parts"]
    assert corpus.split.sources[0]["skipped"] == split.sources[0]["skipped"]
    for k, v in stats.items():
        assert np.allclose(corpus.stats[k], v, atol=1e-5), k
    mx, my = corpus.windows("train")
    assert mx.shape == (len(x), x.shape[-1], 64) and my.shape == (len(y), 192, 64)
    s = corpus.stats  # the same windows, standardised alike
    got = mx[np.arange(len(mx))]
    assert np.allclose(got, ((x - s["mean_x"]) / s["std_x"]).transpose(0, 2, 1), atol=1e-5)
    assert np.allclose(my[np.arange(len(my))], ((y - s["mean_y"]) / s["std_y"]).transpose(0, 2, 1), atol=1e-5)
    vx, _ = corpus.windows("val")
    assert len(vx) == len(make_windows(split.val)[0])
    # the second open reads nothing again: the caches (and the reasons of the skipped takes) are reused
    capsys.readouterr()
    again = DatasetMmap.open_datasets([ds], cache_dir=tmp_path / "cache", fps=30.0, seed=0, build_cache=False)
    assert again.split.sources[0]["skipped"] == split.sources[0]["skipped"]
    assert "no finger motion" in capsys.readouterr().err


def test_train_cli_mmap_on_a_dataset_root(tmp_path, capsys):
    trees.write_amass(tmp_path / "amass")
    out = tmp_path / "run"
    assert main(["train", "--mmap", "--data", str(tmp_path / "amass"), "--out", str(out), *TINY]) == 0
    err = capsys.readouterr().err
    assert "amass (memory-mapped): train" in err
    assert (out / "mmap_cache" / "amass").is_dir()
    ck = torch.load(out / "last.pt", weights_only=True)
    assert ck["data"]["datasets"][0]["dataset"] == "amass"
    assert json.loads((out / "split.json").read_text())["datasets"][0]["split"].startswith("held-out subjects")


def test_a_dataset_root_given_twice_is_read_once_by_the_mmap_path(tmp_path, capsys):
    """Dataset roots and --mmap do not read through collect_clips: the --data paths are made unique before."""
    trees.write_amass(tmp_path / "amass")
    out = tmp_path / "run"
    root = tmp_path / "amass"
    assert main(["train", "--mmap", "--data", str(root), str(root), "--out", str(out), *TINY]) == 0
    err = capsys.readouterr().err
    assert f"note: --data names the same data more than once; read once, dropped: {root} (given twice)" in err
    assert len(json.loads((out / "split.json").read_text())["datasets"]) == 1


def test_train_refuses_missing_or_unreadable_data_in_one_line(tmp_path, capsys):
    """A user's wrong path or bad file: exit 2 and a message naming it, not a traceback."""
    out = tmp_path / "run"
    for extra in ([], ["--mmap"]):
        assert main(["train", "--data", str(tmp_path / "nope"), "--out", str(out), *TINY, *extra]) == 2
        assert f"--data: no such file or folder: {tmp_path / 'nope'}" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["train", "--data", str(tmp_path / "empty"), "--out", str(out), *TINY]) == 2
    assert "holds no motion files" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    np.savez(bad, arms=np.zeros((10, 5, 3)))
    for extra in ([], ["--mmap"]):
        assert main(["train", "--data", str(bad), "--out", str(out), *TINY, *extra]) == 2
        err = capsys.readouterr().err.splitlines()
        assert [ln for ln in err if ln.startswith("b2h-robot train:")][0].startswith(f"b2h-robot train: {bad}")
        assert not any(ln.startswith("Traceback") for ln in err)
    assert main(["train", "--data", str(tmp_path / "empty"), "--out", str(out), "--init", str(tmp_path / "x.pt"),
                 *TINY]) == 2  # fmt: skip
    assert "--init: no such file or folder" in capsys.readouterr().err
