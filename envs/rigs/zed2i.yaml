# A ZED-2i-like passive stereo camera. Source figures (Stereolabs ZED 2i datasheet): baseline
# 120 mm; field of view up to 110 x 70 deg; depth range 0.3-20 m; HD720 (1280 x 720) a common depth
# mode. The subpixel error 0.07 px is what the datasheet's "< 1 % up to 3 m, < 5 % up to 15 m"
# implies at 1280 px (sigma_Z = Z^2 * 0.07 / (448 px * 0.12 m) = 1.2 % of 9 m at 9 m); the 1/16 px
# step and the 4 px correlation are assumptions. Latency and actuator lags as for d435.
rig: zed2i
depth:
  model: stereo
  baseline_m: 0.12
  width_px: 1280
  hfov_deg: 110
  subpixel_px: 0.07
  subpixel_step_px: 0.0625
  correlation_px: 4
  min_range_m: 0.3
  max_range_m: 20.0
  min_texture: 0.25
  texture_window_px: 9
effects:
  exposure_ms: 8
  auto_exposure_tau_s: 0.3
  noise_sigma: 0.008
latency_ms: 150
actuator_lag_s: {steer: 0.15, throttle_brake: 0.1}
