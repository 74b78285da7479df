"""Memory-mapped Body2Hands windows: the same windows, split and statistics as the clip path."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the train extra (torch)")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.evaluate.dataset import collect_clips, split_clips  # noqa: E402
from b2h_robot.formats.clip import ClipFormatError  # noqa: E402
from b2h_robot.skeleton.rotations import aa_to_matrix, matrix_to_6d  # noqa: E402
from b2h_robot.train.mmap_data import Body2HandsMmap, mmap_trainer_class  # noqa: E402
from b2h_robot.train.nets import GeneratorConfig  # noqa: E402
from b2h_robot.train.trainer import TrainConfig, Trainer  # noqa: E402


def _rot6d(rng, shape, scale=0.6):
    return matrix_to_6d(aa_to_matrix(rng.normal(0.0, scale, shape + (3,)))).astype(np.float32)


def _release(root, windows=(12, 9, 7, 5), seed=0):
    """A fake release: video_data/<speaker>/train/full_{bodies,hands}2.npy in the official layout."""
    rng = np.random.default_rng(seed)
    for i, n in enumerate(windows):
        d = root / "video_data" / f"spk{i}" / "train"
        d.mkdir(parents=True)
        joints = 6 if i % 2 == 0 else 18  # arms only, or a full body (ARMS_ONLY = joints 12..17)
        np.save(d / "full_bodies2.npy", _rot6d(rng, (n, 64, joints)).reshape(n, 64, 6 * joints))
        np.save(d / "full_hands2.npy", _rot6d(rng, (n, 64, 42)).reshape(n, 64, 252))
    return root / "video_data"


def _cfg():
    return TrainConfig(epochs=1, batch_size=8, threads=1, seed=1, max_steps_per_epoch=2,
                       generator=GeneratorConfig(size=16, dropout=0.0))


def test_same_windows_split_and_stats_as_the_clip_path(tmp_path):
    root = _release(tmp_path)
    corpus = Body2HandsMmap.open([root], val_fraction=0.3, test_groups=["spk3"], seed=2)
    assert all(isinstance(s.bodies, np.memmap) and isinstance(s.hands, np.memmap) for s in corpus.speakers)

    clips = collect_clips([root])
    split = split_clips(clips, val_fraction=0.3, test_groups=["spk3"], seed=2)
    for part in ("train", "val", "test"):
        assert [c.name for c in getattr(corpus.split, part)] == [c.name for c in getattr(split, part)], part
    assert corpus.split.val, "the fixture should put a speaker into validation"

    ref = Trainer(_cfg(), split, tmp_path / "ref")  # the clip path: collect_clips -> make_windows in RAM
    mm = mmap_trainer_class(Trainer)(_cfg(), corpus.split, tmp_path / "mm", corpus=corpus)
    for k, v in ref.stats.items():
        np.testing.assert_allclose(mm.stats[k], v, rtol=1e-5, atol=1e-6, err_msg=k)
    assert mm.train_x.shape == ref.train_x.shape and mm.val_y.shape == ref.val_y.shape
    for a, b in ((mm.train_x, ref.train_x), (mm.train_y, ref.train_y), (mm.val_x, ref.val_x), (mm.val_y, ref.val_y)):
        np.testing.assert_allclose(a[np.arange(len(a))], b, atol=2e-4)
        idx = np.array([len(a) - 1, 0, 3])  # unsorted fancy indexing, as the batches do
        np.testing.assert_allclose(a[idx], b[idx], atol=2e-4)
        np.testing.assert_allclose(a[1:4], b[1:4], atol=2e-4)
    rec = mm.run_epoch()
    assert rec["steps"] >= 1 and np.isfinite(rec["train_l1"]) and np.isfinite(rec["val_l1"])


def test_cache_gives_the_same_windows_and_is_reused(tmp_path):
    root = _release(tmp_path, windows=(6, 5))
    plain = Body2HandsMmap.open([root], val_fraction=0.0)
    cached = Body2HandsMmap.open([root], val_fraction=0.0, cache_dir=tmp_path / "cache")
    assert all(isinstance(s.cache_x, np.memmap) for s in cached.speakers)
    assert all(s.cache_x is None for s in plain.speakers)
    px, py = plain.windows("train")
    cx, cy = cached.windows("train")
    idx = np.array([7, 0, 3, 10])
    np.testing.assert_array_equal(px[idx], cx[idx])
    np.testing.assert_array_equal(py[idx], cy[idx])
    for k in plain.stats:
        np.testing.assert_allclose(plain.stats[k], cached.stats[k], rtol=1e-6)
    xfile = next((tmp_path / "cache").glob("*/x.npy"))
    stamp = xfile.stat().st_mtime_ns
    again = Body2HandsMmap.open([root], val_fraction=0.0, cache_dir=tmp_path / "cache")
    assert xfile.stat().st_mtime_ns == stamp and again.speakers[0].cache_x is not None
    # a changed release invalidates its speaker's cache; without permission to build, no cache is used
    np.save(root / "spk0" / "train" / "full_hands2.npy", np.load(root / "spk0" / "train" / "full_hands2.npy")[:, ::-1])
    stale = Body2HandsMmap.open([root], val_fraction=0.0, cache_dir=tmp_path / "cache", build_cache=False)
    assert stale.speakers[0].cache_x is None and stale.speakers[1].cache_x is not None


def test_train_cli_mmap(tmp_path, capsys):
    root = _release(tmp_path, windows=(10, 8, 6))
    out = tmp_path / "run"
    rc = main(["train", "--mmap", "--data", str(root), "--out", str(out), "--epochs", "1", "--batch-size", "8",
               "--size", "16", "--threads", "1", "--max-steps-per-epoch", "2", "--test-speakers", "spk2"])
    assert rc == 0
    assert (out / "last.pt").is_file()
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["epochs"] == 1
    ck = torch.load(out / "last.pt", weights_only=True)
    assert ck["data"]["loading"].startswith("memory-mapped")
    assert ck["data"]["test_groups_held_out"] == ["spk2"]
    assert len(list((out / "mmap_cache").glob("*/manifest.json"))) == 3


def test_errors_name_the_file(tmp_path):
    with pytest.raises(ClipFormatError, match="--mmap needs a dataset root .* holds no clip files"):
        Body2HandsMmap.open([tmp_path])
    root = _release(tmp_path / "r", windows=(4,))
    bad = root / "spk0" / "train" / "full_hands2.npy"
    np.save(bad, np.zeros((3, 64, 252), np.float32))
    with pytest.raises(ClipFormatError, match="full_hands2.npy: 3 windows of 64 frames, but full_bodies2.npy holds 4"):
        Body2HandsMmap.open([root])
