# Tests and smoke runs: the tiny test-only model on small synthetic pairs (seconds per step on a CPU).
model: {name: frsnet_aa_tiny}
data: {name: synthetic, size: [48, 96], mode: layers, length: 8, seed: 0, max_disp: 24}
val: {name: synthetic, size: [48, 96], mode: layers, length: 2, seed: 100000, max_disp: 24, every: 0}
train:
  steps: 6
  batch_size: 2
  lr: 1.0e-3
  precision: fp32
  num_threads: 1
  log_every: 1
  checkpoint_every: 2
  keep_checkpoints: 0
log: {tensorboard: false, progress: false}
out_dir: runs/tiny_test
