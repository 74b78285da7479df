"""The onnxruntime generator runtime: parity with torch, validation, metadata, no torch import."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.model import HandGenerator, default_model_path
from b2h_robot.skeleton.joints import JOINT_LAYOUT_VERSION


def test_importing_the_runtime_never_imports_torch():
    code = (
        "import sys\n"
        "sys.modules['torch'] = None  # as if torch were not installed: any import of it fails\n"
        "sys.modules['onnx'] = None\n"
        "import numpy as np\n"
        "from b2h_robot.model import HandGenerator\n"
        "g = HandGenerator()\n"
        "g.predict(np.zeros((g.window_frames, 6, 3)))\n"
        "print(sys.modules['torch'] is None)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "True"


def test_default_model_metadata_and_shapes():
    g = HandGenerator()
    assert g.path == default_model_path()
    assert g.window_frames == 64 and g.fps == 30.0 and g.image_dim == 0
    assert g.metadata["b2h.joint_layout_version"] == JOINT_LAYOUT_VERSION
    assert g.arm_input == "bonedirs-v1" and g.in_dim == 12  # the rig-invariant input (skeleton.arm_input)
    assert g.metadata["b2h.input_layout"]["shape"] == ["batch", 64, 12]
    assert g.metadata["b2h.output_layout"]["shape"] == ["batch", 64, 192]
    assert "train" in g.metadata["b2h.training_data"]
    rng = np.random.default_rng(0)
    arms = rng.normal(0, 0.3, (64, 6, 3))
    hands = g.predict(arms)
    assert hands.shape == (64, 2, 16, 3) and hands.dtype == np.float32 and np.all(np.isfinite(hands))
    y = g.predict_6d(rng.normal(0, 0.5, (3, 64, g.in_dim)).astype(np.float32))
    assert y.shape == (3, 64, 192)


def test_predict_long_any_length_and_agrees_with_predict_on_one_window():
    g = HandGenerator()
    rng = np.random.default_rng(1)
    arms = np.cumsum(rng.normal(0, 0.02, (150, 6, 3)), axis=0)
    out = g.predict_long(arms)
    assert out.shape == (150, 2, 16, 3)
    assert g.predict_long(arms[:10]).shape == (10, 2, 16, 3)
    one = arms[:64]
    np.testing.assert_allclose(g.predict_long(one, ood_prior=False), g.predict(one), atol=1e-5)


def test_shipped_models_by_name(tmp_path, monkeypatch):
    """'default' and 'small' name the two shipped files (docs/model-card.md): the P = 128 default and the
    P = 64 student, both streaming copies with scores and OOD statistics; a file of that name wins; an
    unknown name is refused with the names listed."""
    from b2h_robot.model import SHIPPED_MODELS, model_path

    assert set(SHIPPED_MODELS) == {"default", "small"}
    sizes = {}
    for name in SHIPPED_MODELS:
        g = HandGenerator(name)
        assert g.path == model_path(name) and g.path.parent == default_model_path().parent and g.path.is_file()
        assert g.crops_output and g.stream_window_frames == 32 and g.ood is not None
        assert {"heldout_procedural", "real_clips"} <= set(g.metadata["b2h.eval"])
        sizes[name] = g.metadata["b2h.training_data"]["train_config"]["generator"]["size"]
    assert HandGenerator("default").path == HandGenerator().path == default_model_path()
    assert sizes == {"default": 128, "small": 64}
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small").write_bytes(b"not a model")
    assert model_path("small") == Path("small")  # a file of that name is what the user means
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        HandGenerator("small")
    with pytest.raises(FileNotFoundError, match="shipped model: default, small"):
        HandGenerator("tiny")


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros((63, 6, 3)), r"expected shape \(64, 6, 3\)"),
        (np.zeros((64, 5, 3)), r"expected shape \(T, 6, 3\)"),
        (np.full((64, 6, 3), np.nan), "non-finite"),
    ],
)
def test_predict_validates_input(bad, match):
    with pytest.raises(ValueError, match=match):
        HandGenerator().predict(bad)


def test_predict_6d_validates_input():
    g = HandGenerator()
    c = g.in_dim
    with pytest.raises(ValueError, match=rf"network input: expected shape \(B, 64, {c}\) \({g.arm_input}\)"):
        g.predict_6d(np.zeros((64, c), np.float32))
    x = np.zeros((1, 64, c), np.float32)
    x[0, 3, 5] = np.inf
    with pytest.raises(ValueError, match="network input: 1 non-finite"):
        g.predict_6d(x)
    with pytest.raises(ValueError, match="body-only"):
        g.predict_6d(np.zeros((1, 64, c), np.float32), image_features=np.zeros((1, 64, 1024), np.float32))


def test_missing_and_foreign_model_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        HandGenerator(tmp_path / "nope.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not an onnx file")
    with pytest.raises(ValueError, match="not a loadable ONNX model") as e:
        HandGenerator(tmp_path / "junk.onnx")
    assert "\n" not in str(e.value)  # onnxruntime's own message folded into one line
    with pytest.raises(IsADirectoryError, match="a folder, expected an ONNX model file"):
        HandGenerator(tmp_path)  # every caller (node, eval, bench) gets the one message, not onnxruntime's


# -- torch <-> onnxruntime parity (needs the train extra) -----------------------------------------



def _random_model(image_dim=0, size=32):
    torch = pytest.importorskip("torch", reason="parity needs the train extra (torch)")
    from b2h_robot.train.nets import Generator, GeneratorConfig, StandardisedGenerator

    torch.manual_seed(0)
    gen = Generator(GeneratorConfig(size=size, image_dim=image_dim))
    for m in gen.modules():  # non-trivial BatchNorm statistics
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.normal_(0, 0.2)
            m.running_var.uniform_(0.5, 2.0)
            with torch.no_grad():
                m.weight.uniform_(0.5, 1.5)
                m.bias.normal_(0, 0.1)
    return StandardisedGenerator(
        gen, torch.randn(36) * 0.1, torch.rand(36) + 0.5, torch.randn(192) * 0.1, torch.rand(192) + 0.5
    ).eval()


def test_parity_torch_vs_onnxruntime(tmp_path):
    torch = pytest.importorskip("torch", reason="parity needs the train extra (torch)")
    from b2h_robot.train.export import export_standardised

    model = _random_model()
    path = export_standardised(model, tmp_path / "m.onnx", fps=30.0, window_frames=64, training_data={"t": 1})
    g = HandGenerator(path)
    x = np.random.default_rng(3).normal(0, 0.5, (4, 64, 36)).astype(np.float32)
    with torch.no_grad():
        ref = model(torch.from_numpy(x)).numpy()
    assert not model.training  # export leaves the caller's module in eval mode
    np.testing.assert_allclose(g.predict_6d(x), ref, atol=1e-4, rtol=0)


def test_parity_with_image_features(tmp_path):
    torch = pytest.importorskip("torch", reason="parity needs the train extra (torch)")
    from b2h_robot.train.export import export_standardised

    model = _random_model(image_dim=24)
    path = export_standardised(model, tmp_path / "img.onnx", fps=30.0, window_frames=64, training_data={})
    g = HandGenerator(path)
    assert g.image_dim == 24
    rng = np.random.default_rng(4)
    x = rng.normal(0, 0.5, (2, 64, 36)).astype(np.float32)
    f = rng.normal(0, 1, (2, 64, 24)).astype(np.float32)
    with torch.no_grad():
        ref = model(torch.from_numpy(x), torch.from_numpy(f)).numpy()
    np.testing.assert_allclose(g.predict_6d(x, f), ref, atol=1e-4, rtol=0)
    with pytest.raises(ValueError, match="image_features: this model needs"):
        g.predict_6d(x)


def test_layout_version_mismatch_is_refused(tmp_path):
    pytest.importorskip("torch", reason="needs the train extra to write a model")
    import onnx

    from b2h_robot.train.export import export_standardised, set_metadata

    path = export_standardised(_random_model(), tmp_path / "m.onnx", fps=30.0, window_frames=64, training_data={})
    proto = onnx.load(str(path))
    set_metadata(proto, {"b2h.joint_layout_version": "some-other-layout"})
    onnx.save(proto, str(tmp_path / "old.onnx"))
    with pytest.raises(ValueError, match="joint_layout_version.*some-other-layout"):
        HandGenerator(tmp_path / "old.onnx")


def test_eval_scores_update(tmp_path):
    pytest.importorskip("torch", reason="needs the train extra to write a model")
    from b2h_robot.train.export import export_standardised, update_eval_scores

    path = export_standardised(_random_model(), tmp_path / "m.onnx", fps=30.0, window_frames=64, training_data={})
    update_eval_scores(path, {"heldout": {"model_mm": 1.5}})
    assert HandGenerator(path).metadata["b2h.eval"] == json.loads('{"heldout": {"model_mm": 1.5}}')


def test_fp16_weight_storage_halves_the_file_and_keeps_outputs(tmp_path):
    pytest.importorskip("torch", reason="needs the train extra to write a model")
    from b2h_robot.train.export import export_standardised, fp16_weights_copy, standardised_from_onnx

    src = export_standardised(_random_model(size=64), tmp_path / "m.onnx", fps=30.0, window_frames=64, training_data={})
    dst = fp16_weights_copy(src, tmp_path / "h.onnx")
    assert dst.stat().st_size < 0.6 * src.stat().st_size
    x = np.random.default_rng(5).normal(0, 0.5, (2, 64, 36)).astype(np.float32)
    a, b = HandGenerator(src).predict_6d(x), HandGenerator(dst).predict_6d(x)
    assert np.abs(a - b).max() < 0.05 * np.abs(a).max()
    torch = pytest.importorskip("torch")
    with torch.no_grad():  # the torch rebuild of the fp16 file uses exactly the rounded weights
        ref = standardised_from_onnx(dst)(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(b, ref, atol=1e-4, rtol=0)


def test_streaming_window_on_a_dynamic_time_copy(tmp_path):
    """A dynamic-time copy computes the same at the trained window, runs shorter windows through
    with_window, carries the recommended streaming window that the stream then uses; a fixed graph refuses."""
    pytest.importorskip("onnx", reason="the dynamic-time copy needs the train extra (onnx)")
    torch = pytest.importorskip("torch", reason="exporting a model needs the train extra (torch)")
    from b2h_robot.node.stream import StreamConfig, StreamingInference
    from b2h_robot.train.export import dynamic_time_copy, export_standardised

    torch.manual_seed(0)
    fixed = export_standardised(_random_model(size=32), tmp_path / "fixed.onnx", fps=30.0, window_frames=64,
                                training_data={"t": 1})  # fmt: skip
    dyn = dynamic_time_copy(fixed, tmp_path / "dyn.onnx", stream_window_frames=32)
    g_fixed, g = HandGenerator(fixed), HandGenerator(dyn)
    assert (g_fixed.dynamic_time, g.dynamic_time) == (False, True)
    assert (g_fixed.crops_output, g.crops_output) == (False, True)
    assert (g.window_frames, g.trained_window_frames, g.stream_window_frames) == (64, 64, 32)
    arms = np.random.default_rng(1).normal(0, 0.4, (64, 6, 3))
    # float32 rounding apart (the cropped tail runs as 2D convolutions) the same hands
    np.testing.assert_allclose(g.predict(arms), g_fixed.predict(arms), rtol=0, atol=1e-5)
    x = g.network_input(arms)[None]
    full = g.predict_6d(x)
    np.testing.assert_allclose(full, g_fixed.predict_6d(x), rtol=0, atol=1e-5)
    for n in (1, 6, 57, 61, 63, 64):  # the cropped decoder tail gives the full window's last n frames
        np.testing.assert_allclose(g.predict_6d(x, last_frames=n), full[:, -n:], rtol=0, atol=1e-5)
        np.testing.assert_array_equal(g_fixed.predict_6d(x, last_frames=n), g_fixed.predict_6d(x)[:, -n:])
    np.testing.assert_allclose(g.predict_frames(arms, slice(50, 64)), g_fixed.predict(arms)[50:], rtol=0, atol=1e-4)
    g32 = g.with_window(32)
    assert g32.window_frames == 32 and g.window_frames == 64 and g32.with_window(32) is g32
    out = g32.predict_frames(arms[-32:], slice(26, 32))
    assert out.shape == (6, 2, 16, 3) and np.all(np.isfinite(out))
    # the last frames barely depend on what lies more than 32 frames back (the network's receptive field),
    # but they do on the 16 frames before the last 16
    np.testing.assert_allclose(out, g.predict(arms)[-6:], atol=1e-3)
    assert not np.allclose(g.with_window(16).predict_frames(arms[-16:], slice(10, 16)), out, atol=1e-3)
    with pytest.raises(ValueError, match="multiple of 4"):
        g.with_window(30)
    with pytest.raises(ValueError, match="time axis is fixed"):
        g_fixed.with_window(32)
    off = {"ood_prior": False}  # these models have no b2h.ood; the prior's notice is not what this tests
    assert StreamingInference(g, StreamConfig(**off)).W == 32  # the metadata's streaming window by default
    assert StreamingInference(g, StreamConfig(window_frames=64, **off)).W == 64
    assert StreamingInference(g_fixed, StreamConfig(**off)).W == 64
    with pytest.raises(ValueError, match="stream.window_frames"):
        StreamingInference(g_fixed, StreamConfig(window_frames=32, **off))


def test_streaming_copy_crops_the_whole_decoder_tail(tmp_path):
    """Both full-resolution convolutions of the decoder tail compute only the frames the last ones need (at
    any window length), and a file that is already a streaming copy is refused with a message."""
    onnx = pytest.importorskip("onnx", reason="the dynamic-time copy needs the train extra (onnx)")
    torch = pytest.importorskip("torch", reason="exporting a model needs the train extra (torch)")
    import onnxruntime as ort

    from b2h_robot.train.export import _decoder_tail, dynamic_time_copy, export_standardised

    torch.manual_seed(3)
    fixed = export_standardised(_random_model(size=32), tmp_path / "fixed.onnx", fps=30.0, window_frames=64,
                                training_data={"t": 1})  # fmt: skip
    tail = _decoder_tail(onnx.load(str(fixed)).graph)
    assert [c.name.split("/")[-2] for c in tail] == ["decoder.10", "decoder.6"]  # the k7 convs at full resolution
    dyn = dynamic_time_copy(fixed, tmp_path / "dyn.onnx", stream_window_frames=32)
    sess = ort.InferenceSession(str(dyn), providers=["CPUExecutionProvider"])
    probe = onnx.load(str(dyn))  # every Conv's output as a graph output, to read the frames each computes
    for n in probe.graph.node:
        if n.op_type == "Conv":
            probe.graph.output.append(onnx.helper.make_empty_tensor_value_info(n.output[0]))
    psess = ort.InferenceSession(probe.SerializeToString(), providers=["CPUExecutionProvider"])
    names = [o.name for o in psess.get_outputs()]
    x = np.random.default_rng(4).normal(0, 0.3, (1, 32, sess.get_inputs()[0].shape[2])).astype(np.float32)
    whole = sess.run(None, {"arms_6d": x, "out_frames": np.array([32], np.int64)})[0]
    for n in (1, 6, 25, 29, 32):
        got = psess.run(None, {"arms_6d": x, "out_frames": np.array([n], np.int64)})
        np.testing.assert_allclose(got[0], whole[:, -n:], rtol=0, atol=1e-5)
        frames = {k.split("/")[-2]: v.shape[-1] for k, v in zip(names[1:], got[1:], strict=True) if "decoder." in k}
        assert frames["decoder.10"] == n and frames["decoder.6"] == min(n + 3, 32)
        assert frames["decoder.1"] == 16  # before the tail's Resize: the whole window
    with pytest.raises(ValueError, match="already a streaming copy"):
        dynamic_time_copy(dyn, tmp_path / "again.onnx")


def test_streaming_window_call_equals_the_checked_public_steps():
    """predict_window_quat (one check, then the unchecked conversions) against the public steps it replaces,
    bit for bit, on the shipped model; its errors stay those of the public steps."""
    g = HandGenerator()
    g = g.with_window(g.stream_window_frames)
    w = g.window_frames
    rng = np.random.default_rng(2)
    frames_list = [slice(w - 6, w), slice(0, w), slice(w - 1, None), slice(2, w - 3), slice(1, w, 2)]
    for i in range(12):
        arms = rng.normal(0, [0.05, 0.5, 2.0][i % 3], (w, 6, 3))
        if i == 0:
            arms[:] = 0.0  # identity rotations
        frames = frames_list[i % len(frames_list)]
        ood_from = [0, None, w // 2, w // 2 + 1, -3][i % 5]
        q, u = g.predict_window_quat(arms, frames, ood_from=ood_from)
        x = g.network_input(arms)[None]
        want_q = g.network_output_quat(g.predict_6d(x)[0][frames])
        if g.crops_output and frames.stop in (w, None) and frames.step in (1, None):
            n = len(range(*frames.indices(w)))
            want_q = g.network_output_quat(g.predict_6d(x, last_frames=n)[0])
        assert q.shape == want_q.shape and np.array_equal(q.view(np.uint64), want_q.view(np.uint64))
        if ood_from is None or g.ood is None or w - ood_from < w // 2:
            assert u is None
        else:
            want_u = float(g.window_unfamiliarity(x[:, max(0, ood_from) :])[0])
            assert abs(u - want_u) <= 1e-12
    got: dict[str, float] = {}
    g.predict_window_quat(arms, slice(w - 6, w), ood_from=0, account=got.__setitem__)
    assert len(got) == 4 and all(v >= 0 for v in got.values())
    bad = np.zeros((w, 6, 3))
    bad[3, 1, 2] = np.inf
    with pytest.raises(ValueError, match=r"arms_aa: 1 non-finite value\(s\)"):
        g.predict_window_quat(bad, slice(w - 6, w))
    with pytest.raises(ValueError, match=rf"arms_aa: expected shape \({w}, 6, 3\)"):
        g.predict_window_quat(np.zeros((w - 1, 6, 3)), slice(0, 4))
    with pytest.raises(ValueError, match=r"arms_aa: expected shape \(T, 6, 3\)"):
        g.predict_window_quat(np.zeros((w, 5, 3)), slice(0, 4))
    with pytest.raises(ValueError, match="non-empty slice"):
        g.predict_window_quat(np.zeros((w, 6, 3)), slice(w, w))
    with pytest.raises(TypeError, match="frames: expected a slice"):
        g.predict_window_quat(np.zeros((w, 6, 3)), np.arange(w - 6, w))


def test_streaming_window_call_takes_the_resampled_quaternions():
    """quats=True (the node's resampled window) gives the axis-angle call's hands and unfamiliarity to float32
    rounding of the network input; wrong shapes and non-unit quaternions are clear errors."""
    from b2h_robot.skeleton.rotations import aa_to_quat

    g = HandGenerator()
    g = g.with_window(g.stream_window_frames)
    w = g.window_frames
    rng = np.random.default_rng(5)
    for scale in (0.0, 0.3, 2.0):
        arms = rng.normal(0, scale, (w, 6, 3))
        q_aa, u_aa = g.predict_window_quat(arms, slice(w - 6, w), ood_from=0)
        q_q, u_q = g.predict_window_quat(aa_to_quat(arms), slice(w - 6, w), ood_from=0, quats=True)
        np.testing.assert_allclose(q_q, q_aa, atol=1e-5)
        assert (u_aa is None) == (u_q is None)
        if u_aa is not None:
            assert abs(u_q - u_aa) <= 1e-5
    with pytest.raises(ValueError, match=r"arms_aa: expected shape \(T, 6, 4\) unit quaternions"):
        g.predict_window_quat(np.zeros((w, 6, 3)), slice(w - 6, w), quats=True)
    with pytest.raises(ValueError, match="expected unit quaternions"):
        g.predict_window_quat(np.full((w, 6, 4), 0.6), slice(w - 6, w), quats=True)
    bad = np.tile([0.0, 0.0, 0.0, 1.0], (w, 6, 1))
    bad[2, 3, 0] = np.nan
    with pytest.raises(ValueError, match=r"arms_aa: 1 non-finite value\(s\)"):
        g.predict_window_quat(bad, slice(w - 6, w), quats=True)
