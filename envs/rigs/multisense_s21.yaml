# A MultiSense-S21-like stereo head, as off-road robots carry. Source figures (Carnegie Robotics
# MultiSense S21 datasheet): baseline 210 mm; 2048 x 1088 imagers with 80 x 49 deg lenses (the
# 4 mm option), depth computed on-board at 1024 x 544 with disparities in 1/16 px; range from
# 0.4 m. The subpixel error 0.1 px, the 5 px correlation and the 60 m cut-off are assumptions.
# Latency and actuator lags as for d435.
rig: multisense_s21
depth:
  model: stereo
  baseline_m: 0.21
  width_px: 1024
  hfov_deg: 80
  subpixel_px: 0.1
  subpixel_step_px: 0.0625
  correlation_px: 5
  min_range_m: 0.4
  max_range_m: 60.0
  min_texture: 0.25
  texture_window_px: 9
effects:
  exposure_ms: 6
  auto_exposure_tau_s: 0.3
  noise_sigma: 0.006
latency_ms: 150
actuator_lag_s: {steer: 0.15, throttle_brake: 0.1}
