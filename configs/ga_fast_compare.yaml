# frsnet_ga against frsnet_ga_fast from the same random init seed on the same synthetic pairs (issue 16,
# the fast GA preset's accuracy cost; docs/ga.md). One thread each, fp32, small pairs so that a CPU
# session trains both:  frsnet train --config configs/ga_fast_compare.yaml model.name=frsnet_ga_fast
model: {name: frsnet_ga}
data: {name: synthetic, size: [96, 192], mode: mixed, length: 100000, seed: 0, max_disp: 32}
val: {name: synthetic, split: val, size: [96, 192], mode: mixed, length: 24, seed: 100000, max_disp: 32,
      every: 50, batch_size: 4}
train:
  steps: 300
  batch_size: 4
  lr: 1.0e-3
  milestones: []
  precision: fp32
  grad_clip: 10.0
  num_threads: 1
  num_workers: 0
  log_every: 10
  checkpoint_every: 50
  keep_checkpoints: 0
  recalibrate_bn: 25
loss:
  # as the bundled recipe: the coarse outputs pulled harder than the defaults
  weights: {"head@48": 0.5, "head@24": 0.5, "head@12": 0.5, "head@6": 0.5}
log: {tensorboard: false, csv: true, progress: true}
out_dir: runs/ga_compare
resume: auto
