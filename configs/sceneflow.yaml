# Stage 1 (paper §4): SceneFlow (FlyingThings3D + Driving + Monkaa), crop 240x576, batch 32 over all
# processes (e.g. 2 GPUs x 16), lr 1e-3, 30 epochs. The paper gives no SceneFlow schedule; we halve
# at epochs 20 and 26 (our choice). Launch:
#   frsnet train --config configs/sceneflow.yaml data.root=/data/SceneFlow val.root=/data/SceneFlow
#   torchrun --nproc_per_node 2 -m frsnet.cli.main train --config configs/sceneflow.yaml data.root=... val.root=...
model: {name: frsnet_aa}
data:
  name: sceneflow
  root: null            # required: data.root=DIR
  split: train
  crop: [240, 576]
  color_jitter: true
  options: {pass_: finalpass}
val:
  name: sceneflow
  root: null            # required: val.root=DIR (the same folder)
  split: test
  limit: 400            # evenly spaced FlyingThings3D TEST pairs per validation
  options: {pass_: finalpass}
  every: 5000
train:
  epochs: 30
  steps: null
  batch_size: 16        # per process
  lr: 1.0e-3
  milestone_epochs: [20, 26]
  gamma: 0.5
  precision: auto       # fp16 + GradScaler on CUDA
  grad_clip: 10.0
  num_workers: 8
  checkpoint_every: 2000
  log_every: 50
  sync_bn: false
loss: {max_disp: 192, gt_resize: area}
out_dir: runs/sceneflow
resume: auto
