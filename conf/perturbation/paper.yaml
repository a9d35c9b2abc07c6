# First setting for the paper's difficulty (standard deviations, normal truncated at 3 sigma).
# The calibration that makes single-press reach the paper's 61.4 % tactile quality belongs to the
# closed-loop issue; these values come from the braille-press sensitivity sheet: the inspector accepts
# about ±0.1 mm of depth, ±0.4 deg of roll/pitch, ±1 mm of x and ±0.8 mm of y around the ideal contact.
name: paper
distribution: normal
placement: {height_mm: 0.05, roll_deg: 0.25, pitch_deg: 0.25, x_mm: 0.5, y_mm: 0.3, yaw_deg: 0.3}
press: {depth_mm: 0.06, roll_deg: 0.2, pitch_deg: 0.2, x_mm: 0.3, y_mm: 0.3}
robot: {repeatability_mm: 0.1, encoder_noise_rad: 2.0e-5}
