"""Data-parallel training with PyTorch DistributedDataParallel under ``torchrun``.

:class:`DistributedTrainer` is the single-process :class:`~b2h_robot.train.trainer.Trainer` (same
generator and discriminator steps, same epoch loop, same every-third-epoch adversarial schedule,
same checkpoint format) with these differences:

- **Process group** from the ``torchrun`` environment (``RANK``, ``WORLD_SIZE``, ``MASTER_ADDR``...):
  ``gloo`` on CPU, ``nccl`` when CUDA is available (``backend=`` overrides). One GPU per process
  (``LOCAL_RANK``).
- **DDP** wraps the generator and the discriminator; gradients are averaged across ranks in
  backward, BatchNorm buffers follow rank 0 (DDP's ``broadcast_buffers``). While the generator's
  adversarial step runs the *frozen* discriminator, that forward goes to the plain module (no
  parameter of it takes a gradient, so there is nothing to reduce); the discriminator's own step
  goes through DDP.
- **Deterministic sharding by rank.** Every rank draws the same global batch order (the
  single-process ``Trainer._batches``, seeded by seed and epoch) and takes its contiguous share of
  each global batch: the global batch stays ``batch_size`` (128 by default) whatever the world size,
  so the learning rate and the number of steps per epoch are those of a single-process run, and the
  sample order does not depend on the world size.
- **Mixed precision on GPU**: forwards run under ``torch.autocast`` in bfloat16 (no loss scaling
  needed), losses in float32. CPU training stays float32.
- **Checkpoints** are written by rank 0 only, with the plain (unwrapped) state dicts, so a
  checkpoint of any world size resumes at any other world size, or in the single-process
  ``b2h-robot train --resume``. Dropout is reseeded per epoch and rank, so a resumed run repeats.
- The wall-clock budget (``time_budget_s``) is decided by rank 0 and broadcast, so all ranks stop
  after the same epoch. Ranks other than 0 write their console output to ``OUT/rank<k>/console.log``
  and their per-epoch log to ``OUT/rank<k>/train_log.jsonl`` (their ``train_*`` losses are their own
  shard's; validation runs on the full validation set on every rank and agrees).

At the end of :meth:`fit` the ranks exchange a SHA-256 digest of their weights, buffers and
optimiser state; they must agree (``rank_digests`` in the summary).

Run (see docs/training.md)::

    torchrun --nproc-per-node 2 -m b2h_robot train --distributed --data corpus/ --out runs/ddp
    torchrun --nproc-per-node 2 -m b2h_robot.train.distributed --data corpus/ --out runs/ddp
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel as DDP

from b2h_robot.evaluate.dataset import Split
from b2h_robot.train.trainer import TrainConfig, Trainer

if TYPE_CHECKING:
    from b2h_robot.train.run_checks import StartCheckpoints

__all__ = [
    "DistributedTrainer",
    "init_process_group",
    "shard_batches",
    "state_digest",
    "checkpoint_digest",
    "run_cli",
    "main",
]


def init_process_group(backend: str | None = None) -> str:
    """Join the ``torchrun`` process group (env:// rendezvous) unless already joined; returns the backend."""
    if dist.is_initialized():
        return dist.get_backend()
    missing = [k for k in ("RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT") if k not in os.environ]
    if missing:
        raise RuntimeError(
            f"--distributed: environment variables {missing} are not set; start with torchrun, e.g. "
            "`torchrun --nproc-per-node 2 -m b2h_robot train --distributed ...` (see docs/training.md)"
        )
    if backend is None:
        backend = "nccl" if torch.cuda.is_available() else "gloo"
    if backend not in ("gloo", "nccl"):
        raise ValueError(f"backend: expected 'gloo' or 'nccl', got {backend!r}")
    if backend == "nccl":
        if not torch.cuda.is_available():
            raise RuntimeError("backend 'nccl' needs CUDA GPUs; use 'gloo' on CPU")
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    # long timeout: rank 0 may spend a while converting the --mmap cache while the others wait
    dist.init_process_group(backend=backend, timeout=datetime.timedelta(hours=2))
    return backend


class _Autocast(nn.Module):
    """Runs ``inner`` under CUDA autocast (bfloat16) and hands back float32."""

    def __init__(self, inner: nn.Module, dtype: torch.dtype = torch.bfloat16) -> None:
        super().__init__()
        self.inner = inner
        self.dtype = dtype

    def forward(self, *args: Any) -> torch.Tensor:
        with torch.autocast(device_type="cuda", dtype=self.dtype):
            out = self.inner(*args)
        return out.float()


class _FreezableDDP(nn.Module):
    """DDP for the discriminator's own step; the plain module while its parameters are frozen."""

    def __init__(self, ddp: DDP, amp_dtype: torch.dtype | None) -> None:
        super().__init__()
        self.ddp = ddp
        self.amp_dtype = amp_dtype

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        module = self.ddp.module
        trainable = any(p.requires_grad for p in module.parameters())
        net = self.ddp if trainable else module
        if self.amp_dtype is None:
            return net(x)
        with torch.autocast(device_type="cuda", dtype=self.amp_dtype):
            out = net(x)
        return out.float()


class DistributedTrainer(Trainer):
    """:class:`Trainer` under DDP; construct it on every rank with the same config and data."""

    def __init__(
        self,
        cfg: TrainConfig,
        split: Split,
        out_dir: str | Path,
        *,
        backend: str | None = None,
        amp: bool | None = None,
    ) -> None:
        self.backend = init_process_group(backend)
        self.rank = dist.get_rank()
        self.world_size = dist.get_world_size()
        out = Path(out_dir)
        if self.rank != 0:
            rank_dir = out / f"rank{self.rank}"
            rank_dir.mkdir(parents=True, exist_ok=True)
            sys.stderr = open(rank_dir / "console.log", "a", buffering=1)  # noqa: SIM115 (lives as long as the rank)
        # the budget is enforced here (rank 0 decides), never by Trainer.fit on each rank alone
        self.time_budget_s = cfg.time_budget_s
        cfg = dataclasses.replace(cfg, time_budget_s=None)
        super().__init__(cfg, split, out if self.rank == 0 else out / f"rank{self.rank}")
        if self.backend == "nccl":
            self.device = torch.device("cuda", torch.cuda.current_device())
        use_amp = self.device.type == "cuda" if amp is None else bool(amp)
        if use_amp and self.device.type != "cuda":
            raise ValueError("amp=True: mixed precision is for CUDA training; CPU training stays float32")
        self.amp_dtype = torch.bfloat16 if use_amp else None
        self.gen_module = self.gen.to(self.device)  # same Parameter objects: the optimisers stay valid
        self.disc_module = self.disc.to(self.device)
        kw: dict[str, Any] = {"device_ids": [self.device.index]} if self.device.type == "cuda" else {}
        # the public-code data flow (bottleneck_path=False) leaves skip1/skip2 out of the output
        unused = not cfg.generator.bottleneck_path
        gen_ddp = DDP(self.gen_module, find_unused_parameters=unused, **kw)  # broadcasts rank 0's weights
        disc_ddp = DDP(self.disc_module, **kw)
        self.gen = _Autocast(gen_ddp, self.amp_dtype) if self.amp_dtype else gen_ddp
        self.disc = _FreezableDDP(disc_ddp, self.amp_dtype)
        self._fit_start: float | None = None

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    # -- the parts that differ from the single-process trainer ---------------------------------------

    def _batches(self, epoch: int) -> list[np.ndarray]:
        """This rank's share of every global batch (same global order on every rank)."""
        return shard_batches(super()._batches(epoch), self.rank, self.world_size)

    def run_epoch(self) -> dict[str, Any]:
        torch.manual_seed(self.cfg.seed * 1_000_003 + (self.epoch + 1) * 7919 + self.rank)  # dropout masks
        rec = super().run_epoch()
        self._sync_buffers(self.disc_module)  # the discriminator's BN statistics follow rank 0, like DDP's
        if self.time_budget_s is not None and self._fit_start is not None:
            stop = torch.tensor([float(time.perf_counter() - self._fit_start >= self.time_budget_s)])
            dist.broadcast(stop.to(self._comm_device), src=0)
            if stop.item() > 0 and self.epoch < self.cfg.epochs:
                print(f"time budget of {self.time_budget_s:.0f} s reached after epoch {self.epoch}; stopping",
                      file=sys.stderr, flush=True)
                self.cfg = dataclasses.replace(self.cfg, epochs=self.epoch)
        return rec

    def validate(self) -> float | None:
        """Every rank validates (same weights, same data); rank 0's value is used by all, so all save alike."""
        val = super().validate()
        if val is None:
            return None
        v = torch.tensor([val], dtype=torch.float64, device=self._comm_device)
        dist.broadcast(v, src=0)
        return float(v.item())

    def fit(self) -> dict[str, Any]:
        self._fit_start = time.perf_counter()
        epochs = self.cfg.epochs
        summary = super().fit()
        self.cfg = dataclasses.replace(self.cfg, epochs=epochs)
        digests = [None] * self.world_size
        dist.all_gather_object(digests, self.state_digest())
        if len(set(digests)) != 1:
            raise RuntimeError(f"ranks disagree on the trained state after epoch {self.epoch}: {digests}")
        summary.update(world_size=self.world_size, backend=self.backend, rank_digests=digests,
                       mixed_precision=str(self.amp_dtype).replace("torch.", "") if self.amp_dtype else "off")
        return summary

    def save(self, path: Path) -> None:
        if self.is_main:
            super().save(path)
        dist.barrier()

    def state(self) -> dict[str, Any]:
        with self._plain_modules():
            st = super().state()
        st["config"]["time_budget_s"] = self.time_budget_s
        st["distributed"] = {"world_size": self.world_size, "backend": self.backend,
                             "mixed_precision": str(self.amp_dtype) if self.amp_dtype else "off"}
        return st

    def resume(self, path: str | Path, ck: dict[str, Any] | None = None) -> None:
        with self._plain_modules():
            super().resume(path, ck)

    def standardised_model(self):
        with self._plain_modules():
            return super().standardised_model()

    # -- helpers ------------------------------------------------------------------------------------

    @property
    def _comm_device(self) -> torch.device:
        return self.device if self.backend == "nccl" else torch.device("cpu")

    def _sync_buffers(self, module: nn.Module) -> None:
        for b in module.buffers():
            dist.broadcast(b, src=0)

    class _Swap:
        def __init__(self, tr: DistributedTrainer) -> None:
            self.tr = tr

        def __enter__(self) -> None:
            self.saved = (self.tr.gen, self.tr.disc)
            self.tr.gen, self.tr.disc = self.tr.gen_module, self.tr.disc_module

        def __exit__(self, *exc: object) -> None:
            self.tr.gen, self.tr.disc = self.saved

    def _plain_modules(self) -> DistributedTrainer._Swap:
        return DistributedTrainer._Swap(self)

    def state_digest(self) -> str:
        """SHA-256 over this rank's weights, buffers and optimiser moments (identical on every rank)."""
        return state_digest(self.gen_module.state_dict(), self.disc_module.state_dict(),
                            self.g_opt.state_dict(), self.d_opt.state_dict())


def shard_batches(global_batches: list[np.ndarray], rank: int, world_size: int) -> list[np.ndarray]:
    """Rank ``rank``'s contiguous share of each global batch (sorted, for locality in memory-mapped data).

    The shares of all ranks partition every global batch exactly; sizes differ by at most one.
    """
    if not 0 <= rank < world_size:
        raise ValueError(f"rank {rank} outside the world of {world_size} processes")
    return [np.sort(np.array_split(np.asarray(b), world_size)[rank]) for b in global_batches]


def state_digest(gen: dict, disc: dict, g_opt: dict, d_opt: dict) -> str:
    """SHA-256 of generator/discriminator state dicts and optimiser states (live or from a checkpoint)."""
    h = hashlib.sha256()
    for sd in (gen, disc):
        for name, t in sorted(sd.items()):
            h.update(name.encode())
            h.update(t.detach().cpu().contiguous().numpy().tobytes())
    for opt in (g_opt, d_opt):
        for i, st in sorted(opt["state"].items()):
            for k in sorted(st):
                v = st[k]
                if torch.is_tensor(v):
                    h.update(f"{i}.{k}".encode())
                    h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def checkpoint_digest(path: str | Path) -> str:
    """:func:`state_digest` of a training checkpoint (equals the ranks' digest of the run that wrote it last)."""
    from b2h_robot.train.trainer import load_checkpoint

    ck = load_checkpoint(path)
    return state_digest(ck["generator"], ck["discriminator"], ck["g_optimizer"], ck["d_optimizer"])


def run_cli(args: Any, cfg: Any, start: StartCheckpoints) -> int:
    """``b2h-robot train --distributed`` / ``--mmap``: the ``launch`` of :func:`b2h_robot.train.launch.run_training`
    (from :mod:`b2h_robot.cli.train` and :func:`main`), after its checks; ``cfg``: the run's configuration, built
    once; ``start``: the checkpoints the checks read (each rank its own).  A wrong path or an unreadable file raises
    (exit 2; torchrun then stops the other ranks)."""
    from b2h_robot.train.args import split_from_args
    from b2h_robot.train.launch import fit_and_report
    distributed = bool(getattr(args, "distributed", False))
    if distributed:
        init_process_group(getattr(args, "backend", None))
    main_rank = not distributed or dist.get_rank() == 0
    if getattr(args, "mmap", False):
        from b2h_robot.train.data_sources import detect_datasets
        from b2h_robot.train.mmap_data import Body2HandsMmap, DatasetMmap, mmap_trainer_class

        cache = Path(args.out) / "mmap_cache"
        if distributed and not main_rank:
            dist.barrier()  # rank 0 builds the cache first
        datasets = detect_datasets(args.data)
        if datasets is not None and any(d.info.key != "body2hands" for d in datasets):
            corpus = DatasetMmap.open_datasets(
                datasets, cache_dir=cache, fps=args.fps, test_speakers=args.test_speakers,
                val_speakers=getattr(args, "val_speakers", None) or None, val_fraction=args.val_fraction,
                seed=args.seed, build_cache=main_rank, arm_input=cfg.arm_input)
        else:
            corpus = Body2HandsMmap.open(args.data, val_fraction=args.val_fraction, test_groups=args.test_speakers,
                                         seed=args.seed, cache_dir=cache, build_cache=main_rank,
                                         arm_input=cfg.arm_input)
        if distributed and main_rank:
            dist.barrier()
        if main_rank:  # said once the data is known to be a dataset root (a refused --data prints only its refusal)
            print(f"--mmap: canonical 6D windows cached in {cache} (converted once)", file=sys.stderr)
        print(corpus.summary(), file=sys.stderr)
        trainer_cls = mmap_trainer_class(DistributedTrainer if distributed else Trainer)
        trainer = trainer_cls(cfg, corpus.split, args.out, corpus=corpus)
    else:
        split = split_from_args(args)
        trainer = DistributedTrainer(cfg, split, args.out) if distributed else Trainer(cfg, split, args.out)
    if args.resume:  # prepare_outputs made sure OUT/last.pt exists
        trainer.resume(Path(args.out) / "last.pt", start.resume)
    del start  # the checkpoints read for the checks are not kept for the run
    n_val = 0 if trainer.val_x is None else len(trainer.val_x)
    print(f"{len(trainer.train_x)} training windows, {n_val} validation windows"
          + (f", rank {trainer.rank} of {trainer.world_size} ({trainer.backend})" if distributed else ""),
          file=sys.stderr)
    fit_and_report(trainer, args, main_rank=main_rank)
    if distributed:
        dist.barrier()
        dist.destroy_process_group()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``torchrun ... -m b2h_robot.train.distributed ARGS``: ``b2h-robot train --distributed ARGS``, the same flow
    (:func:`b2h_robot.train.launch.run_training`) and exit statuses: 2 for a wrong input, 1 for a failure while
    running, 130 interrupted."""
    import argparse

    from b2h_robot.train.args import add_arguments
    from b2h_robot.train.launch import run_training
    from b2h_robot.train.trainer import TrainingFailed

    parser = argparse.ArgumentParser(prog="python -m b2h_robot.train.distributed",
                                     description="b2h-robot train --distributed (under torchrun)")
    add_arguments(parser)
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--distributed" not in argv:
        argv.append("--distributed")
    args = parser.parse_args(argv)
    prog = parser.prog
    try:
        return run_training(args, run_cli)
    except (ValueError, OSError) as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    except TrainingFailed as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
