"""Checkpoint loading/saving: official layout (strict), our own format, mismatch diagnostics,
weights_only refusal of arbitrary pickles."""
from collections import OrderedDict
from pathlib import Path

import pytest
import torch

from regtr_core.inference.checkpoint import FORMAT, load_checkpoint, matching_presets, save_checkpoint
from regtr_core.inference.config import RegTRConfig
from regtr_core.errors import CheckpointMismatchError
from regtr_core.inference.model import RegTR

TINY = dict(first_subsampling_dl=0.05, conv_radius=2.5, num_layers=2, neighborhood_limits=[12, 12],
            first_feats_dim=16, d_embed=24, nhead=2, d_feedforward=32, num_encoder_layers=2)


def test_official_layout_loads_strict(conformance_weights):
    path = conformance_weights("modelnet")
    raw = torch.load(path, weights_only=True)["state_dict"]
    loaded = load_checkpoint(path, config="modelnet")
    assert loaded.format == "official" and loaded.step == 0 and not loaded.model.training
    sd = loaded.model.state_dict()
    assert list(sd) == list(raw)
    assert all(torch.equal(sd[k], raw[k]) for k in raw)
    assert not loaded.model.kpf_encoder.encoder_blocks[0].KPConv.kernel_points.requires_grad
    assert matching_presets(raw) == ["modelnet"]


def test_official_layout_needs_config(conformance_weights):
    with pytest.raises(CheckpointMismatchError, match="official layout.*'3dmatch'"):
        load_checkpoint(conformance_weights("3dmatch"))


def test_wrong_preset_lists_keys_and_suggests(conformance_weights):
    with pytest.raises(CheckpointMismatchError) as err:
        load_checkpoint(conformance_weights("modelnet"), config="3dmatch")
    msg = str(err.value)
    assert "missing keys (23)" in msg and "encoder_blocks.10.KPConv.weights" in msg
    assert "shape differences" in msg and "config='modelnet'" in msg


def test_shape_and_unexpected_keys(tmp_path: Path):
    cfg = RegTRConfig.from_dict(TINY)
    sd = OrderedDict(RegTR(cfg).state_dict())
    sd["feat_proj.bias"] = torch.zeros(7)
    sd["extra.weight"] = torch.zeros(2)
    torch.save({"state_dict": sd, "step": 3}, tmp_path / "bad.pth")
    with pytest.raises(CheckpointMismatchError) as err:
        load_checkpoint(tmp_path / "bad.pth", config=cfg)
    msg = str(err.value)
    assert "feat_proj.bias: checkpoint (7,), model (24,)" in msg
    assert "unexpected keys (1): extra.weight" in msg and "matches none of the presets" in msg


def test_own_format_round_trip(tmp_path: Path):
    cfg = RegTRConfig.from_dict(TINY)
    model = RegTR(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    sched = torch.optim.lr_scheduler.StepLR(opt, 10, 0.5)
    meta = {"input_scaling": {"mode": "auto", "coarse_voxel": 0.1, "target_coarse_points": 300},
            "trained_on": ["synthetic"], "val_recall": 0.9}
    path = save_checkpoint(tmp_path / "sub" / "m.pth", model, cfg, meta, optimizer=opt, scheduler=sched, step=42)
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == FORMAT and set(raw) >= {"config", "state_dict", "metadata", "optimizer", "scheduler"}
    loaded = load_checkpoint(path)
    assert loaded.config == cfg and loaded.metadata == meta and loaded.step == 42 and loaded.format == FORMAT
    for k, v in model.state_dict().items():
        assert torch.equal(loaded.model.state_dict()[k], v)


def test_metadata_must_be_plain(tmp_path: Path):
    cfg = RegTRConfig.from_dict(TINY)
    with pytest.raises(ValueError, match="metadata.bad"):
        save_checkpoint(tmp_path / "m.pth", RegTR(cfg), cfg, {"bad": object()})


class _Payload:
    """Unpickling this would create a marker file (what an unsafe torch.load would do)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def test_arbitrary_pickle_is_refused(tmp_path: Path):
    marker = tmp_path / "executed"
    torch.save({"state_dict": {}, "evil": _Payload(str(marker))}, tmp_path / "evil.pth")
    with pytest.raises(CheckpointMismatchError, match="weights_only=True"):
        load_checkpoint(tmp_path / "evil.pth", config="modelnet")
    assert not marker.exists()


def test_missing_and_garbage_files(tmp_path: Path):
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "nope.pth", config="modelnet")
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointMismatchError):
        load_checkpoint(tmp_path / "junk.pth", config="modelnet")
    torch.save([1, 2, 3], tmp_path / "list.pth")
    with pytest.raises(CheckpointMismatchError, match="not a dict"):
        load_checkpoint(tmp_path / "list.pth", config="modelnet")
