# Twice the paper profile: most single presses are defective.
name: hard
distribution: normal
placement: {height_mm: 0.1, roll_deg: 0.5, pitch_deg: 0.5, x_mm: 1.0, y_mm: 0.6, yaw_deg: 0.6}
press: {depth_mm: 0.12, roll_deg: 0.4, pitch_deg: 0.4, x_mm: 0.6, y_mm: 0.6}
robot: {repeatability_mm: 0.1, encoder_noise_rad: 2.0e-5}
