# Campaign recipe (issue 13), round 2: frsnet_aa_fast warm-started, the full disparity range.
# Round 1 (../shared/warmstart) trained on 0-64 px only, so Middlebury's 30-116 px stayed out of reach.
# Here every synthetic pair draws its own maximum disparity uniformly from 24-128 px, at the same
# 192x384 render size, so throughput per pair is unchanged. Why 128 and not max_disparity (180): the
# hypotheses -D/2 ... D/2-1 give each scale a positive residual of at most (D/2 - 1) = 3 px, so the
# network's positive reach is 3 * (24+12+6+3) = 135 px, and soft-argmin never quite reaches its last
# candidate. (The first 100 steps of round 2 ran on 32-176 px before this was noticed.)
# Devval after 200 steps on [24, 128]: Middlebury better, ETH3D (disparities < 20 px) and the
# 0-16 px bin worse (bad-3 14 -> 32 %), so from step 250 the lower end is 8 px: more small-range pairs.
# Launch on one core (docs/training.md):
#   OMP_NUM_THREADS=1 frsnet train --config configs/campaign_frsnet_aa_fast.yaml \
#       init_weights=../shared/warmstart/frsnet_aa_fast.safetensors data.seed=2
model: {name: frsnet_aa_fast}
init_weights: default
data:
  name: synthetic
  size: [192, 384]
  mode: mixed
  length: 100000
  seed: 2              # a fresh seed per round: round 1 used 0 and 1
  max_disp: [8, 128]   # per-pair maximum, px (steps 0-250 of round 2b: [24, 128], which hurt ETH3D)
  vflip: 0.0
val:
  name: synthetic
  split: val
  size: [192, 384]
  mode: mixed
  length: 24
  seed: 100000
  max_disp: [24, 128]
  every: 100
  batch_size: 4
train:
  steps: 600
  batch_size: 4
  lr: 1.0e-3
  milestones: [450, 530]
  gamma: 0.5
  precision: fp32     # this host has no AMX/avx512_bf16: bf16 autocast measured 1.2x slower than fp32
  grad_clip: 10.0
  num_threads: 1
  num_workers: 1
  log_every: 10
  checkpoint_every: 50
  keep_checkpoints: 1
loss:
  weights: {"head@24": 0.5, "head@12": 0.5, "head@6": 0.5, "head@24/l2": 0.2, "head@12/l2": 0.2, "head@6/l2": 0.2}
export: {snapshots: true}
log: {tensorboard: false, csv: true, progress: true}
out_dir: runs/campaign_r2b
resume: auto
