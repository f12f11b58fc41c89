# Stage 3 (paper §4, AANet's recipe): a few epochs (at most 8) on dense teacher predictions, so that
# regions without LiDAR (the sky, the top rows) get consistent disparity. First:
#   frsnet pseudo-gt --model frsnet_aa --weights TEACHER.safetensors --data-root KITTI2015 -o runs/pgt2015
# then: frsnet train --config configs/pseudo_gt.yaml val.root=KITTI2015
# The paper gives no lr for this stage; 1e-4 (the end of stage 2's schedule is 1.25e-4) is our choice.
model: {name: frsnet_aa}
init_weights: runs/kitti/frsnet_aa.safetensors
data:
  name: kitti2015
  root: runs/pgt2015
  split: trainval
  crop: [384, 1248]
  color_jitter: true
val:
  name: kitti2015
  root: null            # the real KITTI 2015 folder: scores against the LiDAR GT
  split: val
  every: 500
train:
  epochs: 8
  steps: null
  batch_size: 8
  lr: 1.0e-4
  precision: auto
  num_workers: 8
  checkpoint_every: 500
loss: {max_disp: 192, gt_resize: area}   # the pseudo GT is dense
out_dir: runs/pseudo_gt
resume: auto
