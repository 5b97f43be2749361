# Bundled default model (regtr_core/weights/default.pth): a small REGTR trained on procedural
# indoor depth fragments + outdoor LiDAR sweeps (regtr_core.training.synthetic), at ONE fixed scale.
# Every pair is rescaled with regtr_core.inference.scale.estimate_scale(src, tgt, coarse_voxel=0.2,
# target_coarse_points=256) -- the rule the Registrar applies at inference (export.metadata) --
# then voxel-downsampled at 0.07 training units. Run from the repository root:
#   python -m regtr_core.training.datasets.cache configs/train_default.yaml   # builds the pair caches
#   regtr-train configs/train_default.yaml
model:
  first_subsampling_dl: 0.05      # level voxels 0.1 -> 0.2 (coarsest level: 0.2 training units)
  conv_radius: 2.5
  KP_extent: 2.0
  num_layers: 3
  neighborhood_limits: [40, 40, 40]
  first_feats_dim: 64
  d_embed: 128
  nhead: 4
  d_feedforward: 256
  num_encoder_layers: 3
  r_p: 0.2                        # InfoNCE radii (coarse voxel x1 / x2, as 3DMatch)
  r_n: 0.4
data:
  train:
    name: cached_pairs
    path: runs/default/cache_train.npz
    seed: 0
    augment: {noise: 0.01, max_points: 30000, yaw_range_deg: 20.0}
    source: {name: synthetic_mix, n: 900, seed_offset: 0}
    build: {n_pairs: 700, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
            scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
  val:
    name: cached_pairs
    path: runs/default/cache_val.npz
    source: {name: synthetic_mix, n: 80, seed_offset: 1000000}
    build: {n_pairs: 60, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
            scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
train:
  out_dir: runs/default
  seed: 0
  batch_size: 1
  val_batch_size: 1
  lr: 2.0e-4
  weight_decay: 1.0e-4
  clip_grad_norm: 0.1
  lr_step: 4000
  lr_gamma: 0.5
  max_steps: 40000
  ckpt_every: 250
  val_every: 500
  log_every: 25
  num_workers: 1
  threads: 1
  stop_at_utc: "2026-12-14T21:21:00Z"
export:
  path: regtr_core/weights/default.pth
  metadata:
    input_scaling: {mode: auto, coarse_voxel: 0.2, target_coarse_points: 256, input_voxel: 0.07}
    # Registrar polishes the Kabsch pose with point-to-plane ICP on the level-0 clouds (network units)
    refinement: {method: point_to_plane, max_distance: 0.4, min_distance: 0.07, iterations: 15}
    training_data: "procedural synthetic pairs (regtr_core.training.synthetic), configs/train_default.yaml"
