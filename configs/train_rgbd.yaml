# RGB-D profile model (regtr_core/weights/rgbd.pth): the bundled default model fine-tuned on REAL
# RGB-D fragments (dataset `3dmatch_real`, ../shared/data/3dmatch_real) at the default model's own
# input scale, so CPU inference costs the same. Pairs are cached once at that scale
# (regtr_core.training.datasets.cache, the rule the Registrar applies: estimate_scale(coarse_voxel 0.2,
# 256 coarse points), voxel 0.07 training units), then augmented on the fly.
#   train: the 4 train scenes left after holding back sun3d-hotel_umd-maryland_hotel1 (every pair with
#          ground-truth overlap > 10 % at 3.75 cm);
#   val:   100 pairs of the held-back train scene sun3d-hotel_umd-maryland_hotel1 (model selection);
#   the 2 test scenes (hotel3, mit_lab_hj) never enter: the dataset refuses them.
# Commands (repository root, docs/TRAINING.md section 6):
#   python -m regtr_core.training.datasets.cache configs/train_rgbd.yaml
#   regtr-train configs/train_rgbd.yaml          # best validation step -> runs/rgbd/export.pth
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
    path: runs/rgbd/cache_train.npz
    seed: 0
    augment: {noise: 0.005, max_points: 30000}
    source: {name: 3dmatch_real, root: ../shared/data/3dmatch_real, split: train,
             val_scenes: [sun3d-hotel_umd-maryland_hotel1], min_overlap: 0.1}
    build: {n_pairs: 1900, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
            scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
  val:
    name: cached_pairs
    path: runs/rgbd/cache_val.npz
    source: {name: 3dmatch_real, root: ../shared/data/3dmatch_real, split: val,
             val_scenes: [sun3d-hotel_umd-maryland_hotel1], min_overlap: 0.1, max_pairs: 100}
    build: {n_pairs: 100, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
            scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
train:
  out_dir: runs/rgbd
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
  ckpt_every: 250
  val_every: 500
  log_every: 25
  num_workers: 1
  threads: 1
  stop_at_utc: "2026-12-17T13:40:00Z"
export:
  path: runs/rgbd/export.pth
  metadata:
    input_scaling: {mode: auto, coarse_voxel: 0.2, target_coarse_points: 256, input_voxel: 0.07}
    refinement: {method: point_to_plane, max_distance: 0.4, min_distance: 0.07, iterations: 15}
    training_data: "default model fine-tuned on real 3DMatch fragments (4 train scenes), configs/train_rgbd.yaml"
    profile: rgbd
