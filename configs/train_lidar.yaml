# LiDAR profile model (regtr_core/weights/lidar.pth): the bundled default model fine-tuned on REAL LiDAR
# keyframes (dataset `lidar_keyframes`, ../shared/data/lidar_keyframes) at the default model's own input scale,
# so CPU inference costs the same. Pairs 0-40 m apart, labels checked by ICP (issue #25 item 1), cached once at
# that scale (the Registrar's rule: estimate_scale(coarse_voxel 0.2, 256 coarse points), voxel 0.07 training
# units), then augmented on the fly with a uniform yaw of the source.
#   train: the Livox sequences quick-shack, HKU_1, HKU_MB;
#   val:   HKU_2 (Livox) pairs 10-40 m apart with the protocol's random yaw (model selection);
#   the Ouster sequence Riverside02 never enters (the dataset refuses it): it is issue #25's held-out drive.
# Commands (repository root, docs/TRAINING.md section 7):
#   python -m regtr_core.training.datasets.cache configs/train_lidar.yaml
#   regtr-train configs/train_lidar.yaml
model:
  first_subsampling_dl: 0.05
  conv_radius: 2.5
  KP_extent: 2.0
  num_layers: 3
  neighborhood_limits: [40, 40, 40]
  first_feats_dim: 64
  d_embed: 128
  nhead: 4
  d_feedforward: 256
  num_encoder_layers: 3
  r_p: 0.2
  r_n: 0.4
data:
  train:
    name: cached_pairs
    path: runs/lidar/cache_train.npz
    seed: 0
    augment: {noise: 0.01, max_points: 30000, yaw_range_deg: 180.0, scale_range: 1.2}
    source: {name: lidar_keyframes, root: ../shared/data/lidar_keyframes, split: train, min_distance: 0.0,
             max_distance: 40.0, pairs_per_sequence: 2500, random_yaw: false, seed: 0}
    build: {n_pairs: 1500, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
            scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
  val:
    name: cached_pairs
    path: runs/lidar/cache_val.npz
    source: {name: lidar_keyframes, root: ../shared/data/lidar_keyframes, split: val, min_distance: 10.0,
             max_distance: 40.0, pairs_per_sequence: 600, random_yaw: true, seed: 1}
    build: {n_pairs: 60, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
            scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
train:
  out_dir: runs/lidar
  init_weights: regtr_core/weights/default.pth
  seed: 0
  batch_size: 1
  val_batch_size: 1
  lr: 1.0e-4
  weight_decay: 1.0e-4
  clip_grad_norm: 0.1
  lr_step: 6000
  lr_gamma: 0.5
  max_steps: 40000
  ckpt_every: 500
  val_every: 1000
  log_every: 25
  num_workers: 1
  threads: 1
  stop_at_utc: "2026-12-24T02:25:00Z"
export:
  path: runs/lidar/export.pth
  metadata:
    input_scaling: {mode: auto, coarse_voxel: 0.2, target_coarse_points: 256, input_voxel: 0.07}
    refinement: {method: point_to_plane, max_distance: 0.4, min_distance: 0.07, iterations: 15}
    training_data: "default model fine-tuned on real LiDAR keyframes (lidar_keyframes: Livox quick-shack, HKU_1, HKU_MB; research use), configs/train_lidar.yaml"
    profile: lidar
