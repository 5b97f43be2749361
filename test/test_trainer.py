"""Trainer: a tiny run, checkpoint + exact resume, metrics CSV / curves, export, CLI errors."""
import csv
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from regtr_core.inference.checkpoint import load_checkpoint
from regtr_core.cli.train import main as train_main
from regtr_core.training.settings import load_run_config, parse_run_config
from regtr_core.training.trainer import Trainer


def _shapes_npz(path: Path) -> Path:
    rng = np.random.default_rng(0)
    u = rng.normal(size=(6, 256, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    np.savez(path, points=(u * rng.uniform(0.4, 1.0, (6, 1, 3))).astype(np.float32),
             names=np.array([f"shape_{i:04d}" for i in range(6)]), split=np.array(["train"] * 4 + ["test"] * 2))
    return path


def tiny_run(tmp_path: Path, out: str = "run", **train) -> dict:
    """A run tree for a ~0.1 M-parameter model on 64-point ellipsoid pairs."""
    data = str(_shapes_npz(tmp_path / "shapes.npz"))
    settings = dict(out_dir=str(tmp_path / out), batch_size=2, max_steps=4, ckpt_every=2, val_every=2,
                    log_every=1, threads=1, progress=False, seed=3)
    settings.update(train)
    return {
        "model": dict(preset="modelnet", first_feats_dim=16, d_embed=24, nhead=2, d_feedforward=32,
                      num_encoder_layers=2, neighborhood_limits=[20, 20]),
        "data": {"train": {"name": "modelnet", "root": data, "split": "train", "num_points": 64},
                 "val": {"name": "modelnet", "root": data, "split": "test", "num_points": 64}},
        "train": settings,
    }


def _state(trainer: Trainer) -> dict:
    return {k: v.detach().clone() for k, v in trainer.model.state_dict().items()}


def test_exact_resume_and_outputs(tmp_path):
    straight = Trainer(parse_run_config(tiny_run(tmp_path, "a")))
    straight.fit()
    ref = _state(straight)

    tree = tiny_run(tmp_path, "b", max_steps=2)
    tree["export"] = {"path": str(tmp_path / "export" / "model.pth"), "metadata": {"input_scaling": {"mode": "none"}}}
    first = Trainer(parse_run_config(tree))
    ckpt = first.fit()
    assert ckpt.name == "model-2.pth"
    tree["train"]["max_steps"] = 4
    resumed = Trainer(parse_run_config(tree))
    resumed.fit(resume=ckpt)
    assert resumed.step == 4
    got = _state(resumed)
    assert got.keys() == ref.keys()
    for key in ref:
        assert torch.equal(got[key], ref[key]), key
    assert resumed.optimizer.state_dict()["state"][0]["step"] == straight.optimizer.state_dict()["state"][0]["step"]

    out = tmp_path / "b"
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    train_rows = [r for r in rows if r["phase"] == "train"]
    val_rows = [r for r in rows if r["phase"] == "val"]
    assert [int(r["step"]) for r in train_rows] == [1, 2, 3, 4]  # the resumed run continues the CSV
    assert [int(r["step"]) for r in val_rows] == [2, 4]
    assert all(0.0 <= float(r["val_recall"]) <= 1.0 for r in val_rows)
    assert (out / "curves.png").stat().st_size > 0
    assert sorted(p.name for p in (out / "ckpt").glob("*.pth")) == ["model-2.pth", "model-4.pth"]
    loaded = load_checkpoint(out / "best.pth")
    assert loaded.config.first_feats_dim == 16
    exported = load_checkpoint(tmp_path / "export" / "model.pth")
    assert exported.metadata["input_scaling"] == {"mode": "none"}
    assert "training" in exported.metadata


def test_run_config_validation(tmp_path):
    tree = tiny_run(tmp_path)
    bad = dict(tree, train={**tree["train"], "learning_rate": 1})
    with pytest.raises(ValueError, match="unknown train keys"):
        parse_run_config(bad)
    with pytest.raises(ValueError, match="name"):
        parse_run_config(dict(tree, data={"train": {"root": "x"}}))
    with pytest.raises(ValueError, match="stop_at_utc"):
        parse_run_config(dict(tree, train={**tree["train"], "stop_at_utc": "tomorrow"}))
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(tree))
    assert load_run_config(path).model.d_embed == 24


def test_cli_reports_bad_config(tmp_path, capsys):
    assert train_main([str(tmp_path / "missing.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    tree = tiny_run(tmp_path)
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(tree))
    with pytest.raises(ValueError, match="not a resumable"):
        Trainer(parse_run_config(tree)).resume(_write_plain_ckpt(tmp_path))


def _write_plain_ckpt(tmp_path: Path) -> Path:
    path = tmp_path / "plain.pth"
    torch.save({"state_dict": {}}, path)
    return path


def test_stop_at_time_checkpoints_and_stops(tmp_path):
    tree = tiny_run(tmp_path, max_steps=50, stop_at_utc="2000-01-01T00:00:00Z")
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(tree))
    assert train_main([str(path), "--no-progress"]) == 0
    assert (tmp_path / "run" / "ckpt" / "model-1.pth").is_file()


def test_init_weights_starts_from_a_checkpoint(tmp_path):
    """``train.init_weights``: the run starts from another checkpoint's model weights (fine-tuning);
    a checkpoint of another layout is refused by name."""
    tree = tiny_run(tmp_path, "pre", max_steps=2)
    tree["export"] = {"path": str(tmp_path / "pre.pth"), "metadata": {}}
    Trainer(parse_run_config(tree)).fit()
    pre = load_checkpoint(tmp_path / "pre.pth").model.state_dict()
    tuned = Trainer(parse_run_config(tiny_run(tmp_path, "tuned", init_weights=str(tmp_path / "pre.pth"))))
    for key, value in tuned.model.state_dict().items():
        assert torch.equal(value, pre[key]), key
    fresh = Trainer(parse_run_config(tiny_run(tmp_path, "fresh", seed=4)))
    assert any(not torch.equal(v, pre[k]) for k, v in fresh.model.state_dict().items())
    other = tiny_run(tmp_path, "other", init_weights=str(tmp_path / "pre.pth"))
    other["model"]["d_embed"] = 32
    with pytest.raises(ValueError, match="pre.pth"):
        Trainer(parse_run_config(other))


def test_cli_export_writes_a_step_with_the_run_metadata(tmp_path):
    tree = tiny_run(tmp_path, "run", max_steps=2)
    tree["export"] = {"path": str(tmp_path / "best_export.pth"), "metadata": {"input_scaling": {"mode": "none"}}}
    run_file = tmp_path / "run.yaml"
    run_file.write_text(yaml.safe_dump(tree))
    assert train_main([str(run_file), "--no-progress"]) == 0
    ckpt = tmp_path / "run" / "ckpt" / "model-2.pth"
    assert train_main([str(run_file), "--export", str(ckpt), str(tmp_path / "step2.pth")]) == 0
    loaded = load_checkpoint(tmp_path / "step2.pth")
    assert loaded.step == 2 and loaded.metadata["input_scaling"] == {"mode": "none"}
    assert loaded.metadata["training"]["source"] == str(ckpt)
    state = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    for key, value in loaded.model.state_dict().items():
        assert torch.equal(value, state[key]), key
    assert train_main([str(run_file), "--export", str(tmp_path / "missing.pth"), str(tmp_path / "x.pth")]) == 2
