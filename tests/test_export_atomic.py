"""Every ONNX file export writes goes through one helper (``train.export.save_model``) that writes a temporary file
next to the target and renames it into place: a write that fails for real (here a file size limit, as a full disk)
leaves an existing model byte-identical and no temporary behind."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch", reason="export needs the train extra (torch)")
pytest.importorskip("onnx")


ROOT = Path(__file__).resolve().parents[1]
SMALL_MODEL = ROOT / "models" / "b2h_small.onnx"
LIMIT = 100_000  # bytes: every model written here is larger

#: each writer of b2h_robot.train.export, over an existing model file, under RLIMIT_FSIZE (a write past it: EFBIG)
SCRIPT = r"""
import json, resource, sys
from pathlib import Path
from b2h_robot.train import export as ex

d, ckpt, clips = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
src, half = d / "src.onnx", d / "half.onnx"
writers = {
    "export_checkpoint": lambda t: ex.export_checkpoint(ckpt, t),
    "update_eval_scores": lambda t: ex.update_eval_scores(t, {"x": {"model_mm": 1.0}}),
    "update_ood_stats": lambda t: ex.update_ood_stats(t, [clips]),
    "fp16_weights_copy": lambda t: ex.fp16_weights_copy(src, t),
    "fp32_weights_copy": lambda t: ex.fp32_weights_copy(half, t),
    "dynamic_time_copy": lambda t: ex.dynamic_time_copy(src, t, 32),
}
resource.setrlimit(resource.RLIMIT_FSIZE, (SIZE_LIMIT_BYTES, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
got = {}
for name, write in writers.items():
    try:
        write(d / f"{name}.onnx")
        got[name] = "written"
    except Exception as e:
        got[name] = f"{type(e).__name__}: {e}"
print(json.dumps(got))
""".replace("SIZE_LIMIT_BYTES", str(LIMIT))


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_a_failed_write_leaves_the_existing_model_and_no_temporary(tiny_run, tmp_path):
    from b2h_robot.train.export import export_checkpoint, fp16_weights_copy

    ckpt, corp = tiny_run
    d = tmp_path / "models"
    d.mkdir()
    export_checkpoint(ckpt, d / "src.onnx")  # the full-window model the copies are made from
    fp16_weights_copy(d / "src.onnx", d / "half.onnx")
    names = ["export_checkpoint", "update_eval_scores", "update_ood_stats", "fp16_weights_copy", "fp32_weights_copy",
             "dynamic_time_copy"]
    for name in names:
        shutil.copy(SMALL_MODEL, d / f"{name}.onnx")  # an existing model each writer would replace
    assert all(p.stat().st_size > LIMIT for p in d.iterdir())
    before = _listing(d)
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(d), str(ckpt), str(corp)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    assert set(got) == set(names)
    assert _listing(d) == before  # every model byte-identical, no temporary left
    for name in names:
        target = d / f"{name}.onnx"
        assert got[name].startswith(f"OSError: {target}: the ONNX model could not be written (File too large); "
                                    "the existing file is unchanged"), (name, got[name])


def test_the_command_line_says_it_in_one_line_and_keeps_the_model(tiny_run, tmp_path):
    """``b2h-robot export CKPT --out EXISTING.onnx`` cut short by the limit: exit 2, one line, the old model kept."""
    import resource

    ckpt, _ = tiny_run
    model = tmp_path / "m.onnx"
    shutil.copy(SMALL_MODEL, model)
    before = _listing(tmp_path)

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

    p = subprocess.run([sys.executable, "-m", "b2h_robot", "export", str(ckpt), "--out", str(model)],
                       preexec_fn=limit, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert _listing(tmp_path) == before
    assert p.stderr.splitlines()[0] == (f"b2h-robot export: {model}: the ONNX model could not be written (File too "
                                        "large); the existing file is unchanged"), p.stderr


def test_a_successful_write_replaces_the_file_and_keeps_its_permissions(tmp_path):
    import onnx

    from b2h_robot.train.export import save_model, set_metadata

    target = tmp_path / "m.onnx"
    shutil.copy(SMALL_MODEL, target)
    target.chmod(0o640)
    link = tmp_path / "link.onnx"
    link.symlink_to(target.name)
    proto = onnx.load(str(SMALL_MODEL))
    set_metadata(proto, {"b2h.test": "new"})
    assert save_model(proto, link) == link
    assert link.is_symlink()  # written through the link, as onnx.save did
    assert {p.key: p.value for p in onnx.load(str(target)).metadata_props}["b2h.test"] == "new"
    assert target.stat().st_mode & 0o777 == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.onnx", "m.onnx"]


def test_every_onnx_writer_goes_through_save_model():
    source = (ROOT / "b2h_robot" / "train" / "export.py").read_text()
    inside = source[source.index("def save_model"):source.index("def set_metadata")]
    assert len(re.findall(r"onnx\.save(_model)?\(", source)) == len(re.findall(r"onnx\.save(_model)?\(", inside)) == 1
