# Smaller variant of the authors' `modelnet` preset, trained on the ModelNet40 *airplane* train split
# (../shared/data/modelnet_airplane_2048.npz, 626 shapes) with the RPM-Net/REGTR partial-crop chain
# (p_keep 0.7, rotation <= 45 deg per Euler axis, translation <= 0.5, 717 points), validated on the
# airplane test split (100 shapes, deterministic pairs). Research use only: ModelNet data and any
# weights trained on it stay under runs/ and are never bundled (see ../shared/data/README.md).
#   regtr-train configs/train_modelnet_small.yaml
model:
  preset: modelnet                 # geometry of the paper: dl 0.03, conv radius 2.75, 2 levels, limits 50
  first_feats_dim: 128             # paper: 512
  d_embed: 128                     # paper: 256
  nhead: 4                         # paper: 8
  d_feedforward: 256               # paper: 1024
  num_encoder_layers: 3            # paper: 6
  r_p: 0.12
  r_n: 0.24
data:
  train: {name: modelnet, root: ../shared/data/modelnet_airplane_2048.npz, split: train, p_keep: 0.7, seed: 0}
  val: {name: modelnet, root: ../shared/data/modelnet_airplane_2048.npz, split: test, p_keep: 0.7, max_shapes: 20}
train:
  out_dir: runs/modelnet_small
  seed: 0
  batch_size: 2                    # paper: 4 (CPU budget)
  val_batch_size: 2
  lr: 1.0e-4
  weight_decay: 1.0e-4
  clip_grad_norm: 0.1
  lr_step: 127800
  lr_gamma: 0.5
  max_steps: 20000
  ckpt_every: 50
  val_every: 150
  log_every: 10
  num_workers: 0
  threads: 1
  stop_at_utc: "2026-12-14T20:50:00Z"
