"""Generator runtime (onnxruntime + numpy; importing this package never imports torch)."""

from b2h_robot.model.generator import DEFAULT_MODEL_NAME, SHIPPED_MODELS, HandGenerator, default_model_path, model_path

__all__ = ["HandGenerator", "default_model_path", "model_path", "DEFAULT_MODEL_NAME", "SHIPPED_MODELS"]
