# Stage 2 (paper §4): fine-tune on KITTI 2012 + 2015 from the SceneFlow weights; crop 384x1248
# (KITTI frames are ~375x1242: RandomCrop pads), batch 16 over all processes, 1000 epochs, lr 1e-3
# halved at epochs 400, 600, 800. data.root holds kitti2012/ and kitti2015/ (or set
# data.options.roots=[DIR2012, DIR2015]). Sparse LiDAR GT: nearest resizing per scale.
model: {name: frsnet_aa}
init_weights: runs/sceneflow/frsnet_aa.safetensors
data:
  name: kitti
  root: null            # required
  split: train          # every 5th frame held out for val; use trainval for a benchmark submission
  crop: [384, 1248]
  color_jitter: true
val:
  name: kitti2015
  root: null            # required: the KITTI 2015 folder
  split: val
  every: 2000
train:
  epochs: 1000
  steps: null
  batch_size: 8         # per process (2 GPUs -> 16)
  lr: 1.0e-3
  milestone_epochs: [400, 600, 800]
  gamma: 0.5
  precision: auto
  num_workers: 8
  checkpoint_every: 1000
  log_every: 20
loss: {max_disp: 192, gt_resize: nearest}
out_dir: runs/kitti
resume: auto
