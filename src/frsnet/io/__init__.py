"""Reading and writing images, disparity/depth maps, calibration and point clouds."""
