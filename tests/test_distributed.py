"""DDP training: two real CPU processes (gloo on loopback) train identically, resume at world size 1."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the train extra (torch)")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.formats.clip import Clip, save_clip  # noqa: E402
from b2h_robot.train.distributed import checkpoint_digest, shard_batches, state_digest  # noqa: E402

TINY = ["--epochs", "2", "--adv-every", "2", "--batch-size", "8", "--size", "16", "--threads", "1",
        "--max-steps-per-epoch", "3", "--lr", "1e-3", "--seed", "5"]


def _clip(seed: int, n: int = 256) -> Clip:
    """Smooth random arms; fingers curl with the elbow (learnable)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    arms = 0.4 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, (6, 3)) * t[:, None, None] + rng.uniform(0, 6, (6, 3)))
    hands = np.zeros((n, 2, 16, 3))
    for side in (0, 1):
        curl = 0.6 * (1 + np.tanh(3 * arms[:, 4 + side, 1]))
        hands[:, side, 1:, 2] = curl[:, None] * (1 if side == 0 else -1)
    return Clip(fps=30.0, arms=arms, hands=hands, meta={"speaker": "ab"[seed % 2], "source": "test"})


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_shards_partition_every_global_batch():
    rng = np.random.default_rng(0)
    batches = [rng.permutation(100)[i : i + 10] for i in range(0, 100, 10)] + [rng.permutation(7)]
    for world in (1, 2, 3, 4):
        shards = [shard_batches(batches, r, world) for r in range(world)]
        for k, b in enumerate(batches):
            parts = [s[k] for s in shards]
            assert sorted(np.concatenate(parts).tolist()) == sorted(b.tolist())
            assert max(map(len, parts)) - min(map(len, parts)) <= 1
        assert [s.tolist() for s in shard_batches(batches, world - 1, world)] == [
            s.tolist() for s in shard_batches(batches, world - 1, world)
        ]
    with pytest.raises(ValueError, match="rank 2"):
        shard_batches(batches, 2, 2)


def test_distributed_needs_torchrun(tmp_path, monkeypatch, capsys):
    for k in ("RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT"):
        monkeypatch.delenv(k, raising=False)
    save_clip(_clip(0), tmp_path / "c.npz")
    argv = ["train", "--distributed", "--data", str(tmp_path / "c.npz"), "--out", str(tmp_path / "o"), *TINY]
    assert main(argv) == 2  # one line, no traceback
    assert "torchrun" in capsys.readouterr().err


def test_the_distributed_entry_gives_the_exit_statuses_of_b2h_robot_train(tmp_path, monkeypatch, capsys):
    """One launch flow (b2h_robot.train.launch): a wrong option is 2 and a checkpoint that cannot be written (a full
    disk) is 1 under torchrun too, as in ``b2h-robot train``."""
    import torch.distributed as dist

    from b2h_robot.train import distributed

    env = {"RANK": "0", "WORLD_SIZE": "1", "LOCAL_RANK": "0", "MASTER_ADDR": "127.0.0.1",
           "MASTER_PORT": str(_free_port())}
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    save_clip(_clip(0), tmp_path / "a.npz")
    save_clip(_clip(1), tmp_path / "b.npz")
    data = ["--data", str(tmp_path / "a.npz"), str(tmp_path / "b.npz")]
    assert distributed.main([*data, "--out", str(tmp_path / "o"), *TINY, "--epochs", "0"]) == 2
    assert "--epochs" in capsys.readouterr().err

    def full_disk(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", full_disk)
    try:
        assert distributed.main([*data, "--out", str(tmp_path / "r"), *TINY, "--backend", "gloo"]) == 1
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()
    err = capsys.readouterr().err
    assert "b2h_robot.train.distributed: [Errno 28] No space left on device" in err and "last epoch written" in err


def test_two_processes_train_identically_and_resume_at_world_size_one(tmp_path):
    data = tmp_path / "clips"
    data.mkdir()
    for i in range(6):
        save_clip(_clip(i), data / f"c{i}.npz")
    out = tmp_path / "run"
    env = dict(os.environ, MASTER_ADDR="127.0.0.1", OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr", "127.0.0.1",
           "--master-port", str(_free_port()), "-m", "b2h_robot", "train", "--distributed",
           "--data", str(data), "--out", str(out), *TINY]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["world_size"] == 2 and summary["backend"] == "gloo" and summary["epochs"] == 2
    d0, d1 = summary["rank_digests"]
    assert d0 == d1, "ranks hold different weights"
    assert checkpoint_digest(out / "last.pt") == d0  # the checkpoint is exactly what both ranks hold

    # each rank trained on its own shard (different training losses), validated alike
    log0 = [json.loads(x) for x in (out / "train_log.jsonl").read_text().splitlines()]
    log1 = [json.loads(x) for x in (out / "rank1" / "train_log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log0] == [r["epoch"] for r in log1] == [1, 2]
    assert [r["adversarial"] for r in log0] == [False, True]  # the every-Nth-epoch schedule is unchanged
    assert all(r["steps"] == 3 for r in log0 + log1)
    assert log0[-1]["val_l1"] == pytest.approx(log1[-1]["val_l1"], abs=1e-12)
    assert log0[-1]["train_l1"] != log1[-1]["train_l1"]
    assert not (out / "rank1" / "last.pt").exists()  # only rank 0 writes checkpoints

    # resume at world size 1 in the single-process trainer: the exact state, then one more epoch
    from b2h_robot.cli.main import build_parser
    from b2h_robot.train.args import config_from_args, split_from_args
    from b2h_robot.train.trainer import Trainer

    args = build_parser().parse_args(["train", "--data", str(data), "--out", str(out), *TINY, "--epochs", "3"])
    tr = Trainer(config_from_args(args), split_from_args(args), out)
    tr.resume(out / "last.pt")
    assert tr.epoch == 2
    assert state_digest(tr.gen.state_dict(), tr.disc.state_dict(), tr.g_opt.state_dict(), tr.d_opt.state_dict()) == d0
    summary1 = tr.fit()
    assert summary1["epochs"] == 3
    log = [json.loads(x) for x in Path(out / "train_log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [1, 2, 3]
    assert np.isfinite(log[-1]["train_l1"])
