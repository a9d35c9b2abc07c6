# The paper's difficulty, calibrated (standard deviations, normal truncated at 3 sigma).
# Calibration sweep (README, "Calibrating the paper profile"): `braille-read -m 'strategies=[single]'
# perturbation.scale=0.3,0.45,0.6,0.75` on the first setting (press depth 0.1 mm, roll/pitch 0.4 deg,
# x/y 0.4 mm; placement height 0.05 mm, roll/pitch 0.1 deg, x 0.5 mm, y 0.4 mm, yaw 0.2 deg) gave
# single-press tactile quality 79.5 / 64.9 / 52.2 / … %; interpolating to the paper's 61.4 % gives
# scale 0.49, rounded to 0.5 and baked into the values below.
name: paper
distribution: normal
scale: 1.0
placement: {height_mm: 0.025, roll_deg: 0.05, pitch_deg: 0.05, x_mm: 0.25, y_mm: 0.2, yaw_deg: 0.1}
press: {depth_mm: 0.05, roll_deg: 0.2, pitch_deg: 0.2, x_mm: 0.2, y_mm: 0.2}
robot: {repeatability_mm: 0.1, encoder_noise_rad: 2.0e-5}
