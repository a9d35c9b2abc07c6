# Twice the calibrated paper profile (this was the first, uncalibrated setting): single presses reach
# only ≈ 25 % tactile quality. The same correlation along a line as `paper`.
name: hard
distribution: normal
scale: 1.0
placement: {height_mm: 0.05, roll_deg: 0.1, pitch_deg: 0.1, x_mm: 0.5, y_mm: 0.4, yaw_deg: 0.2}
press: {depth_mm: 0.1, roll_deg: 0.4, pitch_deg: 0.4, x_mm: 0.4, y_mm: 0.4, correlation_length_mm: 48.0}
robot: {repeatability_mm: 0.1, encoder_noise_rad: 2.0e-5}
