"""REGTR trainer: AdamW + grad clipping + StepLR (spec §11), checkpoints with exact resume,
validation with registration metrics, metrics CSV + PNG curves, ``torchrun`` data parallelism.

Files written under ``train.out_dir`` (rank 0 only):

* ``ckpt/model-<step>.pth`` — resumable checkpoint (our format + ``optimizer``/``scheduler``; the
  trainer position lives in ``metadata["trainer"]``); the last ``keep_last`` are kept;
* ``best.pth`` — weights of the best validation step (our format);
* ``metrics.csv`` — one ``train`` row per ``log_every`` steps (means over the window) and one ``val``
  row per validation; ``curves.png`` — plot of it; ``run_config.yaml`` — the run file as parsed.

Exactness of resume: sample order is a function of ``(seed, epoch)`` (:class:`EpochSampler`), dataset
randomness of ``(seed, epoch, index)`` (datasets expose ``set_epoch``), and the model has no dropout,
so a resumed run reproduces the uninterrupted one bit for bit on the same machine/thread count.
"""
from __future__ import annotations

import csv
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch
import yaml
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from regtr_core.inference.checkpoint import load_checkpoint, save_checkpoint
from regtr_core.training.datasets import build_dataset
from regtr_core.training.datasets.collate import PairBatch, PairCollate
from regtr_core.training.losses import LossWeights, regtr_loss
from regtr_core.evaluation.metrics import invert_poses, rotation_angle_deg
from regtr_core.inference.model import RegTR
from regtr_core.training.curves import plot_curves
from regtr_core.training.distributed import DistInfo, all_reduce_mean, barrier, init_distributed
from regtr_core.training.sampler import EpochSampler
from regtr_core.training.settings import RunConfig

__all__ = ["LossModule", "Trainer", "validation_errors", "CSV_FIELDS"]

CSV_FIELDS = ["phase", "step", "epoch", "lr", "total", "overlap", "correspondence", "feature", "grad_norm",
              "step_s", "val_recall", "val_rre_mean", "val_rte_mean", "val_rre_median", "val_rte_median"]
LOSS_KEYS = ("total", "overlap", "correspondence", "feature")
VAL_ROT_DEG = 10.0
VAL_TRANS = 0.1


class LossModule(nn.Module):
    """Model + loss in one forward, so DistributedDataParallel sees every trained parameter
    (including the InfoNCE ``feature_criterion.W``)."""

    def __init__(self, model: RegTR, weights: LossWeights) -> None:
        super().__init__()
        self.model = model
        self.weights = weights

    def forward(self, batch: PairBatch) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """Losses (dict of scalars, ``total`` included) and the raw model outputs."""
        out = self.model(batch.pyramid, batch.batch_size)
        w_un = self.model.feature_criterion_un.W if self.weights.feature_un > 0 else None
        losses = regtr_loss(out, batch.overlap[-1], batch.pyramid.lengths[-1], batch.poses,
                            self.model.feature_criterion.W, self.weights, w_feat_un=w_un)
        return losses, out


def validation_errors(pose_pred: np.ndarray, pose_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Training-validation errors (spec §12): ΔT = T_pred ∘ T_gt⁻¹ -> (rot deg, ‖t(ΔT)‖), each (B,).

    ``pose_pred`` (B, 3|4, 4) and ``pose_gt`` (B, 4, 4), src -> tgt.
    """
    pred = np.tile(np.eye(4), (pose_pred.shape[0], 1, 1))
    pred[:, :3, :] = pose_pred[:, :3, :]
    delta = pred @ invert_poses(pose_gt)
    return rotation_angle_deg(delta[:, :3, :3]), np.linalg.norm(delta[:, :3, 3], axis=-1)


def _loss_weights(run: RunConfig) -> LossWeights:
    cfg = run.model
    return LossWeights(overlap=cfg.wt_overlap, correspondence=cfg.wt_corr, feature=cfg.wt_feature,
                       feature_un=cfg.wt_feature_un, r_p=cfg.r_p, r_n=cfg.r_n)


def _batch_to(batch: PairBatch, device: torch.device) -> PairBatch:
    if device.type == "cpu":
        return batch
    return PairBatch(batch.pyramid.to(device), batch.poses.to(device), [o.to(device) for o in batch.overlap],
                     batch.names, batch.extras)


class Trainer:
    """Runs one training run described by a :class:`RunConfig` (see module docstring)."""

    keep_last = 3

    def __init__(self, run: RunConfig, dist_info: Optional[DistInfo] = None) -> None:
        self.run = run
        self.s = run.train
        self.dist = dist_info or init_distributed(self.s.device)
        if self.s.threads:
            torch.set_num_threads(int(self.s.threads))
        self.out_dir = Path(self.s.out_dir)
        torch.manual_seed(self.s.seed)
        np.random.seed(self.s.seed)
        self.model = RegTR(run.model)
        if self.s.init_weights:
            self.model.load_state_dict(load_checkpoint(self.s.init_weights, run.model).model.state_dict())
        self.model = self.model.to(self.dist.device)
        self.weights = _loss_weights(run)
        if self.weights.feature_un <= 0:
            self.model.feature_criterion_un.W.requires_grad_(False)
        if self.weights.feature <= 0:
            self.model.feature_criterion.W.requires_grad_(False)
        self.loss_module = LossModule(self.model, self.weights)
        self.net: nn.Module = self.loss_module
        if self.dist.distributed:
            self.net = DistributedDataParallel(self.loss_module)
        params = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(params, lr=self.s.lr, weight_decay=self.s.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.StepLR(self.optimizer, step_size=self.s.lr_step,
                                                         gamma=self.s.lr_gamma)
        self.collate = PairCollate(run.model.pyramid_kwargs())
        self.train_set = self._dataset(run.train_data)
        self.val_set = self._dataset(run.val_data) if run.val_data is not None else None
        self.step = 0
        self.epoch = 0
        self.batch_in_epoch = 0
        self.best_score: Optional[list[float]] = None
        self.best_step = -1

    # ------------------------------------------------------------------ setup helpers
    @staticmethod
    def _dataset(spec: dict[str, Any]) -> Any:
        kwargs = {k: v for k, v in spec.items() if k != "name"}
        return build_dataset(spec["name"], **kwargs)

    def _loader(self, dataset: Any, batch_size: int, sampler: Any) -> DataLoader:
        return DataLoader(dataset, batch_size=batch_size, sampler=sampler, collate_fn=self.collate,
                          num_workers=self.s.num_workers, drop_last=False)

    # ------------------------------------------------------------------ checkpoints
    def _trainer_state(self) -> dict[str, Any]:
        return {"epoch": self.epoch, "batch_in_epoch": self.batch_in_epoch, "best_score": self.best_score,
                "best_step": self.best_step, "world_size": self.dist.world_size, "seed": self.s.seed}

    def save(self) -> Path:
        """Write ``ckpt/model-<step>.pth`` (resumable) and prune old ones; returns its path."""
        path = save_checkpoint(self.out_dir / "ckpt" / f"model-{self.step}.pth", self.model, self.run.model,
                               metadata={"trainer": self._trainer_state(), "run_config": self.run.raw},
                               optimizer=self.optimizer, scheduler=self.scheduler, step=self.step)
        ckpts = sorted((self.out_dir / "ckpt").glob("model-*.pth"), key=lambda p: int(p.stem.split("-")[1]))
        for old in ckpts[: -self.keep_last]:
            old.unlink()
        return path

    def resume(self, path: str | Path) -> None:
        """Restore model, optimizer, scheduler and trainer position from a ``ckpt/model-*.pth``."""
        ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(ckpt, dict) or "optimizer" not in ckpt or "trainer" not in ckpt.get("metadata", {}):
            raise ValueError(f"{path} is not a resumable trainer checkpoint (needs optimizer + trainer state)")
        state = ckpt["metadata"]["trainer"]
        if int(state["world_size"]) != self.dist.world_size:
            raise ValueError(f"{path} was written with {state['world_size']} processes; resume with the same "
                             f"number (now {self.dist.world_size}) to keep the sample order exact")
        self.model.load_state_dict(ckpt["state_dict"], strict=True)
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.step = int(ckpt["step"])
        self.epoch, self.batch_in_epoch = int(state["epoch"]), int(state["batch_in_epoch"])
        self.best_score, self.best_step = state["best_score"], int(state["best_step"])

    # ------------------------------------------------------------------ logging
    def _csv_path(self) -> Path:
        return self.out_dir / "metrics.csv"

    def _open_csv(self) -> None:
        """Create metrics.csv, or on resume drop rows written after the resumed step."""
        path = self._csv_path()
        rows = []
        if path.is_file() and self.step > 0:
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) <= self.step]
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
            writer.writeheader()
            writer.writerows(rows)

    def _write_row(self, row: dict[str, Any]) -> None:
        with open(self._csv_path(), "a", newline="") as f:
            csv.DictWriter(f, fieldnames=CSV_FIELDS).writerow({k: row.get(k, "") for k in CSV_FIELDS})

    # ------------------------------------------------------------------ validation
    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        """Mean validation loss and registration metrics of the final layer on the val set."""
        assert self.val_set is not None
        self.model.eval()
        loader = self._loader(self.val_set, self.s.val_batch_size, None)
        totals, rot, trans = [], [], []
        for i, batch in enumerate(loader):
            if self.s.val_max_batches is not None and i >= self.s.val_max_batches:
                break
            batch = _batch_to(batch, self.dist.device)
            losses, out = self.loss_module(batch)
            totals.append(float(losses["total"]))
            r, t = validation_errors(out["pose"][-1].double().cpu().numpy(), batch.poses.double().cpu().numpy())
            rot.append(r)
            trans.append(t)
        self.model.train()
        rot_all, trans_all = np.concatenate(rot), np.concatenate(trans)
        return {
            "total": float(np.mean(totals)),
            "val_recall": float(np.mean((rot_all < VAL_ROT_DEG) & (trans_all < VAL_TRANS))),
            "val_rre_mean": float(rot_all.mean()),
            "val_rte_mean": float(trans_all.mean()),
            "val_rre_median": float(np.median(rot_all)),
            "val_rte_median": float(np.median(trans_all)),
        }

    def _after_validation(self, metrics: dict[str, float]) -> None:
        """Log a val row, keep ``best.pth`` (score = recall, then lower val loss), update the export."""
        self._write_row({"phase": "val", "step": self.step, "epoch": self.epoch, **metrics})
        score = [metrics["val_recall"], -metrics["total"]]
        if self.best_score is None or score > self.best_score:
            self.best_score, self.best_step = score, self.step
            meta = {"training": {"step": self.step, **metrics, "run_config": self.run.raw}}
            save_checkpoint(self.out_dir / "best.pth", self.model, self.run.model, metadata=meta, step=self.step)
            if self.run.export is not None:
                export_meta = dict(self.run.export.get("metadata") or {})
                export_meta.update(meta)
                save_checkpoint(self.run.export["path"], self.model, self.run.model, metadata=export_meta,
                                step=self.step)
        plot_curves(self._csv_path(), self.out_dir / "curves.png", title=str(self.out_dir.name))

    # ------------------------------------------------------------------ main loop
    def _should_stop(self) -> bool:
        stop_at = self.s.stop_time()
        flag = torch.tensor(float(stop_at is not None and datetime.now(timezone.utc) >= stop_at))
        return bool(all_reduce_mean(flag) > 0)

    def _train_step(self, batch: PairBatch) -> dict[str, float]:
        t0 = time.perf_counter()
        losses, _ = self.net(_batch_to(batch, self.dist.device))
        self.optimizer.zero_grad(set_to_none=True)
        losses["total"].backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.s.clip_grad_norm)
        self.optimizer.step()
        self.scheduler.step()
        if not torch.isfinite(losses["total"]):
            raise FloatingPointError(f"non-finite loss at step {self.step}: {losses}")
        vals = {k: float(losses[k].detach()) for k in LOSS_KEYS}
        vals["grad_norm"] = float(grad_norm)
        vals["step_s"] = time.perf_counter() - t0
        return vals

    def fit(self, resume: Optional[str | Path] = None) -> Path:
        """Train until ``max_steps`` (or ``stop_at_utc``); returns the path of the last checkpoint."""
        if resume is not None:
            self.resume(resume)
        if self.dist.is_main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            (self.out_dir / "run_config.yaml").write_text(yaml.safe_dump(self.run.raw, sort_keys=False))
            self._open_csv()
        bar = None
        if self.dist.is_main and self.s.progress:
            from tqdm import tqdm

            bar = tqdm(total=self.s.max_steps, initial=self.step, desc=self.out_dir.name, dynamic_ncols=True)
        self.model.train()
        window: list[dict[str, float]] = []
        last_ckpt = None
        stop = self.step >= self.s.max_steps
        while not stop:
            if hasattr(self.train_set, "set_epoch"):
                self.train_set.set_epoch(self.epoch)
            sampler = EpochSampler(len(self.train_set), self.s.batch_size, seed=self.s.seed, epoch=self.epoch,
                                   rank=self.dist.rank, world_size=self.dist.world_size,
                                   start_batch=self.batch_in_epoch)
            for batch in self._loader(self.train_set, self.s.batch_size, sampler):
                window.append(self._train_step(batch))
                self.step += 1
                self.batch_in_epoch += 1
                if bar is not None:
                    bar.set_postfix(loss=f"{window[-1]['total']:.3f}", ep=self.epoch, refresh=False)
                    bar.update(1)
                if self.dist.is_main and (self.step % self.s.log_every == 0 or self.step == self.s.max_steps):
                    mean = {k: float(np.mean([w[k] for w in window])) for k in window[0]}
                    self._write_row({"phase": "train", "step": self.step, "epoch": self.epoch,
                                     "lr": self.scheduler.get_last_lr()[0], **mean})
                    window = []
                stop = self.step >= self.s.max_steps or self._should_stop()
                if self.val_set is not None and (self.step % self.s.val_every == 0 or stop):
                    if self.dist.is_main:
                        self._after_validation(self.validate())
                    barrier()
                if self.step % self.s.ckpt_every == 0 or stop:
                    if self.dist.is_main:
                        last_ckpt = self.save()
                    barrier()
                if stop:
                    break
            else:
                self.epoch += 1
                self.batch_in_epoch = 0
        if bar is not None:
            bar.close()
        if self.dist.is_main and last_ckpt is None:
            last_ckpt = self.save()
        if self.dist.is_main and self._csv_path().is_file():
            plot_curves(self._csv_path(), self.out_dir / "curves.png", title=str(self.out_dir.name))
        return last_ckpt if last_ckpt is not None else self.out_dir / "ckpt" / f"model-{self.step}.pth"

