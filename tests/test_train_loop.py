"""Training: tiny configurations on small learnable clips (loss goes down, resume is exact, CLI)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the train extra (torch)")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.evaluate.dataset import NamedClip, collect_clips, make_windows, split_clips  # noqa: E402
from b2h_robot.formats.clip import Clip, save_clip  # noqa: E402
from b2h_robot.model import HandGenerator  # noqa: E402
from b2h_robot.train.nets import GeneratorConfig  # noqa: E402
from b2h_robot.train.trainer import TrainConfig, Trainer, motion_gap  # noqa: E402


def learnable_clip(seed: int, n: int = 256, speaker: str = "a") -> Clip:
    """Smooth random arms; fingers curl with the elbow angle (a function the network can learn)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    arms = np.zeros((n, 6, 3))
    for j in range(6):
        for a in range(3):
            f, ph = rng.uniform(0.2, 1.0), rng.uniform(0, 2 * np.pi)
            arms[:, j, a] = 0.4 * np.sin(2 * np.pi * f * t + ph)
    hands = np.zeros((n, 2, 16, 3))
    for side in (0, 1):
        curl = 0.6 * (1 + np.tanh(3 * arms[:, 4 + side, 1]))
        hands[:, side, 1:, 2] = curl[:, None] * (1 if side == 0 else -1)
        hands[:, side, 0, 0] = 0.5 * arms[:, 4 + side, 0]
    return Clip(fps=30.0, arms=arms, hands=hands, meta={"speaker": speaker, "source": "test"})


def tiny_split(n_clips=4):
    clips = [NamedClip(f"c{i}", "ab"[i % 2], learnable_clip(i, speaker="ab"[i % 2])) for i in range(n_clips)]
    return split_clips(clips, val_fraction=0.25, seed=0)


def tiny_cfg(**kw) -> TrainConfig:
    base = dict(epochs=2, batch_size=8, lr=1e-3, threads=1, seed=3, adv_every=2,
                generator=GeneratorConfig(size=16, dropout=0.0))
    base.update(kw)
    return TrainConfig(**base)


def test_loss_goes_down_in_a_few_steps(tmp_path):
    tr = Trainer(tiny_cfg(), tiny_split(), tmp_path)
    x = torch.from_numpy(tr.train_x[:16])
    y = torch.from_numpy(tr.train_y[:16])
    first = tr.generator_step(x, y, adversarial=False)["l1"]
    for _ in range(15):
        last = tr.generator_step(x, y, adversarial=False)["l1"]
    assert last < 0.7 * first, (first, last)
    d = tr.discriminator_step(x, y)
    g = tr.generator_step(x, y, adversarial=True)
    assert np.isfinite(d["d"]) and np.isfinite(g["g_adv"])


def test_resume_continues_exactly(tmp_path):
    split = tiny_split()
    a = Trainer(tiny_cfg(), split, tmp_path / "a")
    a.fit()
    b = Trainer(tiny_cfg(epochs=1), split, tmp_path / "b")
    b.fit()
    c = Trainer(tiny_cfg(epochs=2), split, tmp_path / "b")
    c.resume(tmp_path / "b" / "last.pt")
    assert c.epoch == 1
    c.fit()
    assert [h["adversarial"] for h in a.history] == [False, True]  # every 2nd epoch here
    for k, v in a.gen.state_dict().items():
        torch.testing.assert_close(v, c.gen.state_dict()[k], rtol=0, atol=1e-6, msg=k)
    assert a.history[-1]["val_l1"] == pytest.approx(c.history[-1]["val_l1"], abs=1e-7)


def test_init_starts_a_new_run_from_weights_with_this_datas_statistics(tmp_path):
    a = Trainer(tiny_cfg(epochs=1), tiny_split(), tmp_path / "a")
    a.fit()
    other = [NamedClip(f"d{i}", "cd"[i % 2], learnable_clip(10 + i, speaker="cd"[i % 2])) for i in range(4)]
    split_b = split_clips(other, val_fraction=0.25, seed=0)
    b = Trainer(tiny_cfg(epochs=1), split_b, tmp_path / "b")
    fresh_stats = {k: v.copy() for k, v in b.stats.items()}
    info = b.init_from(tmp_path / "a" / "best.pt")
    for k, v in a.gen.state_dict().items():
        torch.testing.assert_close(v, b.gen.state_dict()[k], rtol=0, atol=0, msg=k)
    for k, v in fresh_stats.items():  # standardisation stays the new training split's
        np.testing.assert_array_equal(b.stats[k], v)
    assert info["stats_max_abs_change"]["mean_x"] > 0  # the data differ, so the statistics did
    assert b.epoch == 0 and b.history == [] and b.best_val == float("inf")
    assert info["source_epochs"] == 1 and info["val_l1_at_init"] == pytest.approx(b.validate())
    b.fit()
    ck = torch.load(tmp_path / "b" / "best.pt", weights_only=True)
    assert ck["epoch"] == 1 and ck["data"]["init_from"]["checkpoint"].endswith("best.pt")
    wrong = Trainer(tiny_cfg(generator=GeneratorConfig(size=8, dropout=0.0)), split_b, tmp_path / "c")
    with pytest.raises(ValueError, match="--init.*generator config"):
        wrong.init_from(tmp_path / "a" / "best.pt")
    # dropout has no weights: another rate fine-tunes the same weights
    other_rate = Trainer(tiny_cfg(generator=GeneratorConfig(size=16, dropout=0.3)), split_b, tmp_path / "d")
    other_rate.init_from(tmp_path / "a" / "best.pt")
    for k, v in a.gen.state_dict().items():
        torch.testing.assert_close(v, other_rate.gen.state_dict()[k], rtol=0, atol=0, msg=k)
    assert other_rate.gen.config.dropout == 0.3


def teacher_targets(teacher: Trainer, student: Trainer, xs: np.ndarray) -> np.ndarray:
    """What the teacher's network computes on the student's standardised windows ``xs`` (N, C, T), standardised
    with the student's statistics: the training targets distillation must give."""
    s = student.stats
    x_raw = xs.transpose(0, 2, 1) * s["std_x"] + s["mean_x"]
    with torch.inference_mode():
        y_raw = teacher.standardised_model().eval()(torch.from_numpy(x_raw.astype(np.float32))).numpy()
    return ((y_raw - s["mean_y"]) / s["std_y"]).transpose(0, 2, 1)


def test_teacher_outputs_replace_the_training_targets_and_validation_stays_on_ground_truth(tmp_path):
    teacher = Trainer(tiny_cfg(epochs=1), tiny_split(), tmp_path / "t")
    teacher.fit()
    ck = tmp_path / "t" / "best.pt"
    student = Trainer(tiny_cfg(epochs=1, teacher=(str(ck),), generator=GeneratorConfig(size=8, dropout=0.0)),
                      tiny_split(), tmp_path / "s")  # fmt: skip
    plain = Trainer(tiny_cfg(epochs=1, generator=GeneratorConfig(size=8, dropout=0.0)), tiny_split(), tmp_path / "p")
    # the same windows and statistics (from the ground truth), other training targets: the teacher's outputs
    np.testing.assert_array_equal(student.train_x, plain.train_x)
    for k in plain.stats:
        np.testing.assert_array_equal(student.stats[k], plain.stats[k])
    assert np.abs(student.train_y - plain.train_y).mean() > 0.05
    np.testing.assert_array_equal(student.val_y, plain.val_y)
    # the targets are what the teacher's network computes on those windows (standardised with these statistics)
    np.testing.assert_allclose(student.train_y[:4], teacher_targets(teacher, student, student.train_x[:4]),
                               rtol=0, atol=2e-4)  # fmt: skip
    student.fit()
    saved = torch.load(tmp_path / "s" / "best.pt", weights_only=True)["config"]
    assert tuple(saved["teacher"]) == (str(ck),)
    # a checkpoint written when the field was one path (or None) reads as a tuple of teachers
    assert TrainConfig.from_dict({**saved, "teacher": str(ck)}).teacher == (str(ck),)
    assert TrainConfig.from_dict({**saved, "teacher": None}).teacher == ()
    with pytest.raises(ValueError, match="--teacher.*arm input"):
        Trainer(tiny_cfg(teacher=(str(ck),), arm_input="local6d-v1"), tiny_split(), tmp_path / "w")


def test_a_teacher_read_before_the_trainer_gives_the_same_run(tmp_path):
    """The CLI reads the teachers while checking them and hands them on (``teacher=``); the run is the one the
    trainer makes reading them itself: reading a teacher draws nothing from the seeded random generator."""
    from b2h_robot.train.trainer import load_teachers

    Trainer(tiny_cfg(epochs=1), tiny_split(), tmp_path / "t").fit()
    cfg = tiny_cfg(epochs=1, teacher=(str(tmp_path / "t" / "best.pt"),), generator=GeneratorConfig(size=8, dropout=0.0))
    teacher = load_teachers(cfg.teacher, cfg.arm_input, cfg.generator.in_dim, cfg.fps)
    itself = Trainer(cfg, tiny_split(), tmp_path / "a")
    handed = Trainer(cfg, tiny_split(), tmp_path / "b", teacher=teacher)
    np.testing.assert_array_equal(itself.train_y, handed.train_y)
    for (k, a), b in zip(itself.gen.state_dict().items(), handed.gen.state_dict().values(), strict=True):
        assert torch.equal(a, b), k  # the same initial weights
    plain = Trainer(tiny_cfg(epochs=1, generator=cfg.generator), tiny_split(), tmp_path / "p")
    assert all(torch.equal(a, b) for a, b in zip(plain.gen.state_dict().values(), itself.gen.state_dict().values(),
                                                 strict=True))  # fmt: skip
    with pytest.raises(ValueError, match="teacher=: an ensemble was given but the config names no teacher"):
        Trainer(tiny_cfg(epochs=1), tiny_split(), tmp_path / "c", teacher=teacher)


def test_an_ensemble_of_teachers_gives_the_mean_of_their_outputs_as_the_targets(tmp_path):
    teachers = []
    for seed in (0, 1):
        t = Trainer(tiny_cfg(epochs=1, seed=seed), tiny_split(), tmp_path / f"t{seed}")
        t.fit()
        teachers.append(t)
    cks = tuple(str(tmp_path / f"t{seed}" / "best.pt") for seed in (0, 1))
    small = GeneratorConfig(size=8, dropout=0.0)
    both = Trainer(tiny_cfg(epochs=1, teacher=cks, generator=small), tiny_split(), tmp_path / "s")
    one = [Trainer(tiny_cfg(epochs=1, teacher=(ck,), generator=small), tiny_split(), tmp_path / f"s{i}")
           for i, ck in enumerate(cks)]  # fmt: skip
    # two different teachers (else the test proves nothing), and the ensemble's targets are their mean
    assert np.abs(one[0].train_y - one[1].train_y).mean() > 0.01
    np.testing.assert_allclose(both.train_y, (one[0].train_y + one[1].train_y) / 2, rtol=0, atol=2e-4)
    np.testing.assert_allclose(both.train_y[:4], (teacher_targets(teachers[0], both, both.train_x[:4])
                                                  + teacher_targets(teachers[1], both, both.train_x[:4])) / 2,
                               rtol=0, atol=2e-4)  # fmt: skip


def test_teacher_window_distils_the_teacher_on_short_windows_as_well(tmp_path):
    teacher = Trainer(tiny_cfg(epochs=1), tiny_split(), tmp_path / "t")
    teacher.fit()
    ck = (str(tmp_path / "t" / "best.pt"),)
    small = GeneratorConfig(size=8, dropout=0.0)
    student = Trainer(tiny_cfg(epochs=1, teacher=ck, teacher_window=32, generator=small), tiny_split(), tmp_path / "s")
    full = Trainer(tiny_cfg(epochs=1, teacher=ck, generator=small), tiny_split(), tmp_path / "f")
    # the full windows are unchanged; the short windows (32 frames, hop 16) carry the teacher's own outputs on them,
    # which differ from the middle of its full-window outputs (what the streaming node sees at a window's end)
    np.testing.assert_array_equal(student.train_y, full.train_y)
    assert student.short_x.shape[1:] == (student.train_x.shape[1], 32) and len(student.short_x) > len(student.train_x)
    np.testing.assert_allclose(student.short_y[:4], teacher_targets(teacher, student, student.short_x[:4]),
                               rtol=0, atol=2e-4)  # fmt: skip
    # one step reports and trains on both terms; an epoch runs and the checkpoint records the option
    x, y = (torch.from_numpy(a[:8]) for a in (student.train_x, student.train_y))
    short = tuple(torch.from_numpy(a[:8]) for a in (student.short_x, student.short_y))
    logs = student.generator_step(x, y, adversarial=False, short=short)
    assert np.isfinite(logs["l1_short"]) and logs["l1_short"] > 0
    before = [p.detach().clone() for p in student.gen.parameters()]
    student.fit()
    assert any((p - b).abs().max() > 0 for p, b in zip(student.gen.parameters(), before, strict=True))
    assert "train_l1_short" in student.history[-1]
    assert torch.load(tmp_path / "s" / "last.pt", weights_only=True)["config"]["teacher_window"] == 32
    with pytest.raises(ValueError, match="teacher_window=32.*needs a teacher"):
        tiny_cfg(teacher_window=32)
    with pytest.raises(ValueError, match="teacher_window=30.*multiple of 4"):
        tiny_cfg(teacher=ck, teacher_window=30)
    with pytest.raises(ValueError, match="teacher_window=64.*shorter than the training window"):
        tiny_cfg(teacher=ck, teacher_window=64)
    # teacher_tail: the short windows' L1 counts only their last frames (what the streaming node reads)
    student.cfg = tiny_cfg(teacher=ck, teacher_window=32, teacher_tail=6, generator=small)
    student.gen.train()
    with torch.no_grad():
        want_tail = torch.nn.functional.l1_loss(student.gen(short[0])[..., -6:], short[1][..., -6:]).item()
        whole = torch.nn.functional.l1_loss(student.gen(short[0]), short[1]).item()
    assert abs(want_tail - whole) > 1e-4  # the tail is a different number from the whole window's
    got = student.generator_step(x, y, adversarial=False, short=short)["l1_short"]
    assert got == pytest.approx(want_tail, rel=1e-5)
    with pytest.raises(ValueError, match="teacher_tail=40.*1 to teacher_window"):
        tiny_cfg(teacher=ck, teacher_window=32, teacher_tail=40)


def test_teacher_stream_distils_the_frames_the_node_emits(tmp_path):
    teacher = Trainer(tiny_cfg(epochs=1), tiny_split(), tmp_path / "t")
    teacher.fit()
    ck = (str(tmp_path / "t" / "best.pt"),)
    small = GeneratorConfig(size=8, dropout=0.0)
    cfg = tiny_cfg(epochs=1, teacher=ck, teacher_window=16, teacher_stream=5, stream_lookahead=3, generator=small)
    st = Trainer(cfg, tiny_split(), tmp_path / "s")
    # segments of W + K - 1 = 20 frames; the targets: the teacher's window j (frames j .. j + 15) read at 15 - 3 = 12
    assert st.short_x.shape[1:] == (st.train_x.shape[1], 20) and st.short_y.shape[1:] == (st.train_y.shape[1], 5)
    for j in (0, 2, 4):
        want = teacher_targets(teacher, st, st.short_x[:3, :, j : j + 16])[:, :, 12]
        np.testing.assert_allclose(st.short_y[:3, :, j], want, rtol=0, atol=2e-4)
    # the student's own stream: the same windows and frame through its network
    seg = torch.from_numpy(st.short_x[:3])
    st.gen.eval()
    with torch.no_grad():
        got = st.streamed(seg)
        for j in range(5):
            torch.testing.assert_close(got[:, :, j], st.gen(seg[:, :, j : j + 16])[:, :, 12], rtol=0, atol=1e-5)
    # in training too the stream is the eval-mode network's (running BatchNorm statistics, left untouched by it)
    st.gen.train()
    bn = [m.running_mean.clone() for m in st.gen.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    torch.testing.assert_close(st.streamed(seg).detach(), got)
    assert st.gen.training
    assert all(torch.equal(a, m.running_mean) for a, m in
               zip(bn, [m for m in st.gen.modules() if isinstance(m, torch.nn.BatchNorm1d)], strict=True))
    # one step trains on the streamed values and their frame-to-frame changes; an epoch runs (8 // 5 = 1 sequence)
    x, y = (torch.from_numpy(a[:8]) for a in (st.train_x, st.train_y))
    logs = st.generator_step(x, y, adversarial=False, short=(seg, torch.from_numpy(st.short_y[:3])))
    assert logs["l1_stream"] > 0 and logs["delta_stream"] > 0 and "l1_short" not in logs
    assert [len(b) for b in st._short_batches(1, 3)] == [1, 1, 1]
    st.fit()
    assert "train_l1_stream" in st.history[-1]
    bads = [(dict(teacher_stream=5), "needs teacher_window"),
            (dict(teacher_window=16, teacher_tail=4, teacher_stream=5), "no teacher_tail"),
            (dict(teacher_window=16, teacher_stream=1), "2 to 64"),
            (dict(teacher_window=16, teacher_stream=5, stream_lookahead=15), "stream_lookahead=15")]  # fmt: skip
    for bad, msg in bads:
        with pytest.raises(ValueError, match=msg):
            tiny_cfg(teacher=ck, **bad)


def test_motion_gap_measures_how_much_not_where_and_the_speed_term_trains(tmp_path):
    rng = np.random.default_rng(0)
    y = torch.from_numpy(rng.standard_normal((4, 6, 20)).astype(np.float32)).cumsum(-1)
    assert motion_gap(y + 3.0, y).item() == pytest.approx(0.0, abs=1e-6)  # an offset does not move
    assert motion_gap(y.flip(-1), y).item() == pytest.approx(0.0, abs=1e-6)  # the same motion backwards: no gap
    calm = 0.5 * y
    gap = motion_gap(calm, y)
    moved = (y[:, :, 1:] - y[:, :, :-1]).abs().mean(dim=(0, 2))
    assert gap.item() == pytest.approx(0.5 * moved.mean().item(), rel=1e-5)  # half the motion: half the gap
    calm.requires_grad_(True)
    motion_gap(calm, y).backward()
    stepped = calm.detach() - 0.5 * calm.grad / calm.grad.abs().max()
    assert motion_gap(stepped, y).item() < gap.item()  # its gradient makes a calm output move more
    # in training: logged, and part of the loss (a run with the term ends with other weights)
    tr = Trainer(tiny_cfg(epochs=1, speed_weight=2.0), tiny_split(), tmp_path / "a")
    ref = Trainer(tiny_cfg(epochs=1), tiny_split(), tmp_path / "b")
    x, yy = (torch.from_numpy(a[:8]) for a in (tr.train_x, tr.train_y))
    logs = tr.generator_step(x, yy, adversarial=False)
    assert logs["speed_gap"] > 0
    ref.generator_step(x, yy, adversarial=False)
    assert any((p - q).abs().max() > 0 for p, q in zip(tr.gen.parameters(), ref.gen.parameters(), strict=True))
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="speed_weight=.*finite number >= 0"):
            tiny_cfg(speed_weight=bad)
    assert TrainConfig.from_dict({k: v for k, v in ref.cfg.to_dict().items() if k != "speed_weight"}).speed_weight == 0


def test_split_keeps_clips_whole_and_holds_out_speakers():
    clips = [NamedClip(f"c{i}", f"s{i % 3}", learnable_clip(i, n=100)) for i in range(12)]
    s = split_clips(clips, val_fraction=0.3, test_groups=["s2"], seed=1)
    names = [{c.name for c in part} for part in (s.train, s.val, s.test)]
    assert not (names[0] & names[1]) and not (names[0] & names[2]) and not (names[1] & names[2])
    assert sum(map(len, names)) == 12
    assert s.groups("test") == ["s2"] and "s2" not in s.groups("train") + s.groups("val")
    with pytest.raises(ValueError, match="--test-speakers.*nobody"):
        split_clips(clips, test_groups=["nobody"])


def test_windows_64_with_overlap_32():
    clip = NamedClip("c", "a", learnable_clip(0, n=200))
    x, y, idx = make_windows([clip])
    assert x.shape == (5, 64, 12) and y.shape == (5, 64, 192)  # starts 0, 32, 64, 96, 128 (bonedirs-v1: 12 channels)
    np.testing.assert_array_equal(x[1, :32], x[0, 32:])


def test_train_cli_writes_checkpoints_and_exports(tmp_path):
    data = tmp_path / "data"
    for i in range(4):
        save_clip(learnable_clip(i, speaker=f"s{i % 2}"), data / f"s{i % 2}" / f"clip{i}.npz")
    out = tmp_path / "run"
    onnx_path = tmp_path / "m.onnx"
    rc = main(["train", "--data", str(data), "--out", str(out), "--epochs", "1", "--size", "16", "--batch-size", "4",
               "--threads", "1", "--val-fraction", "0.25", "--export", str(onnx_path)])
    assert rc == 0
    assert (out / "last.pt").is_file() and (out / "best.pt").is_file() and (out / "train_log.jsonl").is_file()
    g = HandGenerator(onnx_path)
    td = g.metadata["b2h.training_data"]
    assert td["epochs"] == 1 and td["train"]["sources"] == ["test"]
    assert g.predict(learnable_clip(9).arms[:64]).shape == (64, 2, 16, 3)
    assert len(collect_clips([data])) == 4


def test_body2hands_layout_is_read_per_speaker_and_never_cut_across_windows(tmp_path):
    """video_data/<speaker>/train/full_bodies2.npy + full_hands2.npy (official shapes: N x 64 x 36 / 252)."""
    from b2h_robot.skeleton.rotations import aa_to_6d

    rng = np.random.default_rng(0)
    for spk in ("Oliver", "Seth", "Conan"):
        d = tmp_path / "video_data" / spk / "train"
        d.mkdir(parents=True)
        n = 3
        bodies = aa_to_6d(rng.normal(0, 0.3, (n, 64, 6, 3))).reshape(n, 64, 36)
        hands = aa_to_6d(rng.normal(0, 0.3, (n, 64, 42, 3))).reshape(n, 64, 252)
        np.save(d / "full_bodies2.npy", bodies.astype(np.float32))
        np.save(d / "full_hands2.npy", hands.astype(np.float32))
    clips = collect_clips([tmp_path / "video_data"])
    assert sorted(c.group for c in clips) == ["Conan", "Oliver", "Seth"]
    x, y, idx = make_windows(clips)
    assert x.shape == (9, 64, 12) and y.shape == (9, 64, 192)  # 3 windows each, none across a boundary
    s = split_clips(clips, test_groups=["Conan"], val_fraction=0.3)
    assert s.groups("test") == ["Conan"] and len(s.train) + len(s.val) == 2


def test_tempo_adds_faster_copies_of_every_training_clip(tmp_path):
    from b2h_robot.train.trainer import played_at

    nc = NamedClip("c0", "a", learnable_clip(0, n=240))
    fast = played_at(nc, 1.5, 30.0)
    assert fast.group == "a" and fast.clip.fps == 30.0 and fast.clip.n_frames == 160
    assert fast.clip.meta["tempo"] == 1.5
    # frame 2k of the faster clip is frame 3k of the original (arms and hands alike)
    np.testing.assert_allclose(fast.clip.arms[::2], nc.clip.arms[::3][: len(fast.clip.arms[::2])], atol=1e-6)
    np.testing.assert_allclose(fast.clip.hands[::2], nc.clip.hands[::3][: len(fast.clip.hands[::2])], atol=1e-6)
    split = tiny_split()
    plain = Trainer(tiny_cfg(epochs=1), split, tmp_path / "plain")
    both = Trainer(tiny_cfg(epochs=1, mirror=True, tempo=(1.5,)), split, tmp_path / "tempo")
    # mirrored doubles, a tempo of 1.5 adds 2/3 of that again (fewer frames, so fewer windows)
    assert len(both.train_x) > 2.9 * len(plain.train_x)
    assert len(both.val_x) == len(plain.val_x)  # validation stays the clips as they are
    assert TrainConfig.from_dict(both.cfg.to_dict()).tempo == (1.5,)
    for bad in ((1.0,), (0.1,), (float("nan"),)):
        with pytest.raises(ValueError, match="tempo"):
            tiny_cfg(tempo=bad)


def test_cli_train_tempo_is_checked(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "r"), "--tempo", "1"])
    assert "other than 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "r"), "--tempo", "fast"])
    assert "comma list of factors" in capsys.readouterr().err
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "r"), "--mmap", "--tempo", "1.5"]) == 2
    assert "--tempo need the in-memory loader" in capsys.readouterr().err


def test_input_offset_is_seeded_and_changes_training(tmp_path):
    split = tiny_split()
    runs = {}
    for name, kw in (("plain", {}), ("off_a", {"input_offset_std": 0.5}), ("off_b", {"input_offset_std": 0.5})):
        tr = Trainer(tiny_cfg(epochs=1, **kw), split, tmp_path / name)
        tr.fit()
        runs[name] = tr
    a, b, plain = (runs[k].gen.state_dict() for k in ("off_a", "off_b", "plain"))
    for k in a:  # the same seed draws the same offsets: the same weights
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)
    assert any(not torch.equal(a[k], plain[k]) for k in a)  # and they did change the updates
    np.testing.assert_array_equal(runs["off_a"].train_x, runs["plain"].train_x)  # the stored data is untouched
    assert TrainConfig.from_dict(runs["off_a"].cfg.to_dict()).input_offset_std == 0.5
    with pytest.raises(ValueError, match="input_offset_std"):
        tiny_cfg(input_offset_std=-1.0)


def test_l2_reconstruction_term(tmp_path):
    split = tiny_split()
    tr = Trainer(tiny_cfg(epochs=1, recon_loss="l2"), split, tmp_path / "l2")
    x = torch.from_numpy(tr.train_x[:16])
    y = torch.from_numpy(tr.train_y[:16])
    first = tr.generator_step(x, y, adversarial=False)
    assert set(first) == {"l1", "l2"}
    for _ in range(15):
        last = tr.generator_step(x, y, adversarial=False)
    assert last["l2"] < 0.7 * first["l2"], (first, last)
    assert TrainConfig.from_dict(tr.cfg.to_dict()).recon_loss == "l2"
    assert TrainConfig.from_dict({k: v for k, v in tr.cfg.to_dict().items() if k != "recon_loss"}).recon_loss == "l1"
    with pytest.raises(ValueError, match="recon_loss"):
        tiny_cfg(recon_loss="huber")


def test_ema_averages_the_weights_and_is_what_validation_and_export_use(tmp_path):
    from b2h_robot.train.trainer import load_checkpoint, model_from_checkpoint

    split = tiny_split()
    d = 0.9
    tr = Trainer(tiny_cfg(epochs=2, ema_decay=d), split, tmp_path / "e")
    before = {k: v.clone() for k, v in tr.gen.state_dict().items()}
    x = torch.from_numpy(tr.train_x[:16])
    y = torch.from_numpy(tr.train_y[:16])
    tr.generator_step(x, y, adversarial=False)
    after = tr.gen.state_dict()
    ema = tr.ema.state_dict()
    name = next(k for k, _ in tr.gen.named_parameters())
    assert not torch.equal(before[name], after[name])  # the step moved the weights
    torch.testing.assert_close(ema[name], d * before[name] + (1 - d) * after[name], rtol=0, atol=1e-7)
    bn = next(k for k in after if k.endswith("running_mean"))
    torch.testing.assert_close(ema[bn], after[bn], rtol=0, atol=0)  # BatchNorm statistics are copied
    assert all(not p.requires_grad for p in tr.ema.parameters())

    tr.fit()
    ck = load_checkpoint(tmp_path / "e" / "best.pt")
    assert "generator_ema" in ck and "generator" in ck
    model, _ = model_from_checkpoint(ck)  # what export and a teacher run use: the average
    for k, v in model.generator.state_dict().items():
        torch.testing.assert_close(v, ck["generator_ema"][k], rtol=0, atol=0, msg=k)
    averaged = tr.validate()
    tr.ema, kept = None, tr.ema
    raw = tr.validate()  # the same trainer read through its raw weights
    tr.ema = kept
    assert averaged != pytest.approx(raw, abs=1e-9)
    assert tr.history[-1]["val_l1"] == pytest.approx(averaged, abs=1e-7)

    # resume restores both the weights and their average exactly
    full = Trainer(tiny_cfg(epochs=2, ema_decay=d), split, tmp_path / "f")
    full.fit()
    Trainer(tiny_cfg(epochs=1, ema_decay=d), split, tmp_path / "h").fit()
    cont = Trainer(tiny_cfg(epochs=2, ema_decay=d), split, tmp_path / "h")
    cont.resume(tmp_path / "h" / "last.pt")
    cont.fit()
    for k, v in full.ema.state_dict().items():
        torch.testing.assert_close(v, cont.ema.state_dict()[k], rtol=0, atol=1e-6, msg=k)
    Trainer(tiny_cfg(epochs=1), split, tmp_path / "p").fit()
    with pytest.raises(ValueError, match="trained without"):
        Trainer(tiny_cfg(epochs=2, ema_decay=d), split, tmp_path / "q").resume(tmp_path / "p" / "last.pt")
    assert TrainConfig.from_dict({k: v for k, v in tr.cfg.to_dict().items() if k != "ema_decay"}).ema_decay == 0.0
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="ema_decay"):
            tiny_cfg(ema_decay=bad)


def test_cli_train_ema_decay_is_checked(tmp_path, capsys):
    clips = tmp_path / "clips"
    clips.mkdir()
    save_clip(learnable_clip(0), clips / "a.npz")
    rc = main(["train", "--data", str(clips), "--out", str(tmp_path / "r"), "--ema-decay", "0.999", "--distributed"])
    assert rc == 2
    assert "--ema-decay is only supported by the single-process trainer" in capsys.readouterr().err


def test_train_config_takes_the_one_frame_rate_rule():
    """TrainConfig (the API, and a checkpoint's config read back) refuses what --fps and clip files refuse: the
    rule of formats.clip.fps_problem, 1 to 1000 fps (it took any finite number > 0)."""
    for bad in (0.5, 2000.0, float("nan"), True):
        with pytest.raises(ValueError, match="fps must be"):
            TrainConfig(fps=bad)
    assert TrainConfig(fps=25).fps == 25 and TrainConfig(fps=1000.0).fps == 1000.0
