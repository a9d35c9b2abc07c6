# First setting for the paper's difficulty (standard deviations, normal truncated at 3 sigma).
# The calibration that makes single-press reach the paper's 61.4 % tactile quality belongs to the
# closed-loop issue. Read off the braille-press sensitivity sheet: the inspector accepts about
# 0.2–0.55 mm of gel-plane depth below the dot tops, ±0.4 deg of roll/pitch, ±1 mm of x and ±0.8 mm
# of y around the ideal contact. Placement tilts pivot about the plate centre: 0.1 deg moves the
# ends of a 200 mm plate by ±0.17 mm; the sensor's own tilt errors come from the press term.
name: paper
distribution: normal
placement: {height_mm: 0.05, roll_deg: 0.1, pitch_deg: 0.1, x_mm: 0.5, y_mm: 0.4, yaw_deg: 0.2}
press: {depth_mm: 0.1, roll_deg: 0.4, pitch_deg: 0.4, x_mm: 0.4, y_mm: 0.4}
robot: {repeatability_mm: 0.1, encoder_noise_rad: 2.0e-5}
