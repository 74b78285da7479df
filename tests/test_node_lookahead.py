"""The lookahead predictor streams like the node: more lookahead -> closer to the full-context model."""

from __future__ import annotations

import numpy as np
import pytest

from b2h_robot.model import HandGenerator
from b2h_robot.node.lookahead import StreamingPredictor, parse_lookaheads
from b2h_robot.node.stream import StreamConfig


@pytest.fixture(scope="module")
def random_gen(tmp_path_factory):
    torch = pytest.importorskip("torch", reason="exporting a model on the fly needs the train extra (torch)")
    from b2h_robot.train.export import export_standardised
    from b2h_robot.train.nets import Generator, GeneratorConfig, StandardisedGenerator

    torch.manual_seed(2)
    model = StandardisedGenerator(Generator(GeneratorConfig(size=32)), torch.zeros(36), torch.ones(36) * 0.2,
                                  torch.zeros(192), torch.ones(192)).eval()  # fmt: skip
    return HandGenerator(export_standardised(model, tmp_path_factory.mktemp("m") / "r.onnx", fps=30.0,
                                             window_frames=64, training_data={}))  # fmt: skip


@pytest.mark.parametrize("rate_hz", [30.0, 60.0])
def test_the_pose_for_frame_i_comes_from_the_window_that_ends_at_i_plus_L(random_gen, rate_hz):
    """Exact semantics: the first pose emitted for frame i is frame i of the window that ended at the
    newest frame before the tick (inference runs after the tick), i.e. the window ending at i + L - 1,
    read at its index 63 - (L - 1) (clamped to its last frame for L = 0)."""
    t = (np.arange(140) / 30.0)[:, None, None]
    arms = 0.4 * np.sin(2 * np.pi * 0.6 * t + np.arange(6)[None, :, None] + 0.5 * np.arange(3)[None, None, :])
    for L in (0, 1, 4, 8):
        cfg = StreamConfig(infer_every_ticks=1, blend_ticks=1, ease_s=0.01, speculate=False)  # the plain windows
        out = StreamingPredictor(random_gen, L, config=cfg, rate_hz=rate_hz)(arms)
        assert out.shape == (140, 2, 16, 3) and np.all(np.isfinite(out))
        for i in (80, 100, 120):
            end = i + L - 1
            ref = random_gen.predict(arms[end - 63 : end + 1])[min(63, 63 - (L - 1))]
            np.testing.assert_allclose(out[i], ref, atol=1e-5, err_msg=f"L={L} frame {i}")


def test_parse_lookaheads():
    assert parse_lookaheads("0,2,4,8,16,32") == [0, 2, 4, 8, 16, 32]
    for bad in ("", "a,b", "-1"):
        with pytest.raises(ValueError, match="--lookahead"):
            parse_lookaheads(bad)
    with pytest.raises(ValueError, match=r"--lookahead: .*\[0, 63\]"):  # the model's window is the bound
        parse_lookaheads("64", window=64)
