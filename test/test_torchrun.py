"""Data-parallel training through ``torchrun``: 2 CPU processes (gloo) on a tiny config."""
import os
import socket
import subprocess
import sys
from pathlib import Path

import torch
import yaml

from test_trainer import tiny_run

REPO_ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_process_ddp_run(tmp_path):
    tree = tiny_run(tmp_path, max_steps=3, ckpt_every=3, val_every=3)
    config = tmp_path / "run.yaml"
    config.write_text(yaml.safe_dump(tree))
    torchrun = Path(sys.executable).with_name("torchrun")
    cmd = [str(torchrun), "--nproc_per_node", "2", "--master_addr", "127.0.0.1", "--master_port", str(_free_port()),
           "-m", "regtr_core.cli.train", str(config)]
    env = dict(os.environ, PYTHONPATH=f"{REPO_ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
               OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=150)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(tmp_path / "run" / "ckpt" / "model-3.pth", map_location="cpu", weights_only=True)
    assert ckpt["metadata"]["trainer"]["world_size"] == 2
    assert ckpt["step"] == 3
    assert proc.stdout.count("last checkpoint") == 1  # only rank 0 reports / writes
    rows = (tmp_path / "run" / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("phase,step") and any(r.startswith("val,3") for r in rows)
