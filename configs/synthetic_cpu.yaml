# The bundled weights: frsnet_aa trained on the CPU (2 cores) on on-the-fly synthetic pairs
# (layered scenes + single-photo pairs, 'mixed'). bf16 autocast (AMX/AVX-512-BF16 here), small
# crops; batch and size chosen by measurement (docs/training.md). Run in the background, resumable:
#   nohup frsnet train --config configs/synthetic_cpu.yaml > runs/synthetic_cpu.log 2>&1 &
# and continue after an interruption with the same command (resume: auto).
model: {name: frsnet_aa}
data: {name: synthetic, size: [96, 192], mode: mixed, length: 20000, seed: 0, max_disp: 48}
val: {name: synthetic, size: [96, 192], mode: mixed, length: 16, seed: 100000, max_disp: 48, every: 250}
train:
  steps: 3000            # ~1 pair/s on 2 busy cores: a few hours; extend with train.steps=N + resume
  batch_size: 4
  lr: 1.0e-3
  milestones: [2000, 2600]
  gamma: 0.5
  precision: bf16
  grad_clip: 10.0
  num_threads: 2
  num_workers: 0
  checkpoint_every: 50
  keep_checkpoints: 2
  log_every: 10
loss: {max_disp: 48}
log: {tensorboard: false}
out_dir: runs/synthetic_cpu
resume: auto
export: {name: frsnet_aa.safetensors}
