# A RealSense-D435-like active stereo camera. Source figures (Intel RealSense D400 series
# datasheet, rev. 2019-2023): baseline 50 mm; depth field of view 87 x 58 deg, here 90 deg as
# commonly quoted; 848 x 480 the recommended depth resolution; subpixel RMS error 0.08 px
# (Intel's depth-quality figure is "< 0.1 px" on textured targets); minimum depth about 0.2 m at
# 848 px; depth error grows as RMS = Z^2 * subpixel / (f * B) (Intel's tuning white paper). Its IR
# projector adds texture indoors, but washes out in sunlight, so outdoors it matches on scene
# texture. The matcher's disparity step (1/32 px) and correlation over a 5 px window are
# assumptions, not datasheet figures. Latency: 30 fps (33 ms) frames plus transfer, segmentation
# and planning; 150 ms camera-to-actuation sits in the 100-300 ms typical of real robots.
# Actuator lags are those of a small electric utility vehicle (assumed).
rig: d435
depth:
  model: stereo
  baseline_m: 0.05
  width_px: 848
  hfov_deg: 90
  subpixel_px: 0.08
  subpixel_step_px: 0.03125
  correlation_px: 5
  min_range_m: 0.2
  max_range_m: 10.0
  min_texture: 0.25
  texture_window_px: 7
effects:
  exposure_ms: 8
  auto_exposure_tau_s: 0.25
  noise_sigma: 0.008
latency_ms: 150
actuator_lag_s: {steer: 0.15, throttle_brake: 0.1}
