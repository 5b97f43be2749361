# RGB-D profile model, continued (docs/TRAINING.md section 6, "Later: sensor-shift augmentation and views cut from
# the reconstructions", run `both`): the bundled regtr_core/weights/rgbd.pth trained on (warm restart) with the real
# fragment pairs of configs/train_rgbd.yaml plus as many new pairs of virtual views cut from the same 4 train scenes'
# reconstructions (dataset `3dmatch_views`), every cloud degraded as another depth sensor would see it
# (augment.sensor), at the same input scale. Validation: the held-back train scene hotel1 (model selection
# with benchmarks/select_rgbd_step.py); the 2 test scenes never enter (both datasets refuse them).
# Commands (repository root):
#   python -m regtr_core.training.datasets.cache configs/train_rgbd_continued.yaml   # real pairs (1.5 min) + views (~12 min)
#   regtr-train configs/train_rgbd_continued.yaml    # 8 000 steps, ~30 min on 2 cores; checkpoints every 500 steps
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
    path: [runs/rgbd/cache_train.npz, runs/rgbd_continued/cache_views.npz]
    seed: 0
    augment:
      noise: 0.005
      max_points: 30000
      sensor: {overlap_radius: 0.1, range_noise: 0.01, disparity_step: 0.01, keep_min: 0.7, holes: 3,
               hole_radius: 0.25, crop_prob: 0.5, crop_keep: 0.6}
    source:
      - {name: 3dmatch_real, root: ../shared/data/3dmatch_real, split: train,
         val_scenes: [sun3d-hotel_umd-maryland_hotel1], min_overlap: 0.1}
      - {name: 3dmatch_views, root: ../shared/data/3dmatch_real, split: train,
         val_scenes: [sun3d-hotel_umd-maryland_hotel1], n_pairs: 2600, seed: 1}
    build:
      - {n_pairs: 1900, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
         scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
      - {n_pairs: 1900, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
         scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
  val:
    name: cached_pairs
    path: runs/rgbd/cache_val.npz
    source: {name: 3dmatch_real, root: ../shared/data/3dmatch_real, split: val,
             val_scenes: [sun3d-hotel_umd-maryland_hotel1], min_overlap: 0.1, max_pairs: 100}
    build: {n_pairs: 100, voxel: 0.07, overlap_radius: 0.1, min_overlap_points: 5, workers: 2,
            scaling: {coarse_voxel: 0.2, target_coarse_points: 256}}
train:
  out_dir: runs/rgbd_continued
  init_weights: regtr_core/weights/rgbd.pth
  seed: 0
  batch_size: 1
  val_batch_size: 1
  lr: 5.0e-5
  weight_decay: 1.0e-4
  clip_grad_norm: 0.1
  lr_step: 4000
  lr_gamma: 0.5
  max_steps: 8000
  ckpt_every: 500
  val_every: 2000
  log_every: 25
  num_workers: 0
  threads: 1
export:
  path: runs/rgbd_continued/export.pth
  metadata:
    input_scaling: {mode: auto, coarse_voxel: 0.2, target_coarse_points: 256, input_voxel: 0.07}
    refinement: {method: point_to_plane, max_distance: 0.4, min_distance: 0.07, iterations: 15}
    training_data: "bundled rgbd model trained on with real 3DMatch fragment pairs and views cut from the
      reconstructions of the same 4 train scenes, sensor-shift augmentation, configs/train_rgbd_continued.yaml"
    profile: rgbd
