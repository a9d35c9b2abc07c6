# No perturbation at all: plate exactly at its nominal pose, perfect robot.
name: none
distribution: normal
placement: {height_mm: 0.0, roll_deg: 0.0, pitch_deg: 0.0, x_mm: 0.0, y_mm: 0.0, yaw_deg: 0.0}
press: {depth_mm: 0.0, roll_deg: 0.0, pitch_deg: 0.0, x_mm: 0.0, y_mm: 0.0, correlation_length_mm: 0.0}
robot: {repeatability_mm: 0.0, encoder_noise_rad: 0.0}
