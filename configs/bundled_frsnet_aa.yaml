# Recipe of the bundled default weights (issue 8): FRSNet-AA on on-the-fly synthetic stereo, 2 CPU cores.
# Warm-start a later session from the committed weights with: init_weights=default
model: {name: frsnet_aa}
data:
  name: synthetic
  size: [192, 384]     # rendered directly at this size: no crop needed
  mode: mixed          # layered scenes + single-photo pairs (Watson et al. 2020)
  length: 100000
  seed: 0
  max_disp: 64         # 1/6 of the width, like 192 px on a 1242-px KITTI frame
  vflip: 0.0
val:
  name: synthetic
  split: val
  size: [192, 384]
  mode: mixed
  length: 24
  seed: 100000         # held out: a seed range training never draws
  max_disp: 64
  every: 250
  batch_size: 4
train:
  steps: 4000
  batch_size: 4
  lr: 1.0e-3
  milestones: [2600, 3400]
  gamma: 0.5
  precision: bf16
  grad_clip: 10.0
  num_threads: 2
  num_workers: 1
  log_every: 10
  checkpoint_every: 50
  keep_checkpoints: 1
loss:
  # Stronger deep supervision of the coarser iCFR outputs than the defaults (0.1): every finer scale
  # only corrects them by a few pixels, so the coarse match has to be learnt first. A first run with
  # the defaults sat at the mean-disparity plateau for 200+ steps.
  weights: {"head@24": 0.5, "head@12": 0.5, "head@6": 0.5, "head@24/l2": 0.2, "head@12/l2": 0.2, "head@6/l2": 0.2}
log: {tensorboard: true, csv: true, progress: true}
out_dir: runs/bundled_frsnet_aa
resume: auto
