# REGTR at the paper's 3DMatch geometry, trained on REAL RGB-D fragments: dataset `3dmatch_real`
# (regtr_core/training/datasets/threedmatch_real.py) on ../shared/data/3dmatch_real.
#   train: the 4 train scenes left after holding back sun3d-hotel_umd-maryland_hotel1 (1954 fragment pairs
#          with ground-truth overlap > 10 % at 3.75 cm; paper augmentation);
#   val:   100 pairs of the held-back train scene sun3d-hotel_umd-maryland_hotel1 (no augmentation);
#   the 2 test scenes (hotel3, mit_lab_hj) never enter: the dataset refuses them.
# Building the pair lists computes every pair's overlap once at start (~10 s per scene on 2 CPU cores).
# Meant for a GPU: set `train.device: cuda` (and more `num_workers`); the CPU setting below is what the
# smoke test runs. Inputs are metres at a 2.5 cm voxel, as the official checkpoints: a checkpoint of
# this run loads with `Registrar.from_checkpoint(runs/3dmatch_real/best.pth)` and needs no input scaling.
#   regtr-train configs/train_3dmatch_real.yaml
#   regtr-benchmark 3dmatch --root ../shared/data/3dmatch_real --scenes val \
#       --checkpoint runs/3dmatch_real/best.pth --out runs/3dmatch_real/bench_val      # model selection: val only
model:
  preset: 3dmatch                  # dl 0.025 m, conv radius 2.5, 4 levels, 1024-d features, 6 x 256-d layers
data:
  train:
    name: 3dmatch_real
    root: ../shared/data/3dmatch_real
    split: train
    val_scenes: [sun3d-hotel_umd-maryland_hotel1]
    min_overlap: 0.1
    augment: true                  # paper: perturbation, jitter 0.005, shuffle + 30 000 points, swap
    max_points: 30000
    seed: 0
  val:
    name: 3dmatch_real
    root: ../shared/data/3dmatch_real
    split: val
    val_scenes: [sun3d-hotel_umd-maryland_hotel1]
    min_overlap: 0.1
    max_pairs: 100
train:
  out_dir: runs/3dmatch_real
  seed: 0
  device: cpu                      # cuda on a GPU
  batch_size: 2                    # paper
  val_batch_size: 1
  lr: 1.0e-4                       # paper: AdamW 1e-4, x0.5 every 20 epochs (977 steps per epoch here)
  weight_decay: 1.0e-4
  clip_grad_norm: 0.1
  lr_step: 19540
  lr_gamma: 0.5
  max_steps: 58620                 # 60 epochs
  ckpt_every: 1000
  val_every: 1000
  log_every: 50
  num_workers: 1
  threads: 2
