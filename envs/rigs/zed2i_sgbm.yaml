# zed2i with a real matcher instead of the single-view model: the second camera's view is rendered
# 120 mm to the right and OpenCV's StereoSGBM matches the pair at the segmentation camera's own
# resolution (so its error is that camera's, not a 1280 px pair's). Slower; it is there to check
# the stereo model in the loop (offroad-sim study stereo compares the two frame by frame).
rig: zed2i_sgbm
base: zed2i
depth: {model: sgbm}
