# Twice the paper profile: most single presses are defective.
name: hard
distribution: normal
placement: {height_mm: 0.1, roll_deg: 0.2, pitch_deg: 0.2, x_mm: 1.0, y_mm: 0.8, yaw_deg: 0.4}
press: {depth_mm: 0.16, roll_deg: 0.6, pitch_deg: 0.6, x_mm: 0.6, y_mm: 0.6}
robot: {repeatability_mm: 0.1, encoder_noise_rad: 2.0e-5}
