# braille-calibrate: fit the gel model (twin/gel.py) to real force–indentation presses.
#   braille-calibrate                                   # the shipped Xense G1 presses
#   braille-calibrate data=my_presses.json name=mygel   # your sensor; then --config-dir <out_dir> +sensor@twin.sensor=mygel
#   braille-calibrate 'fit=[gel_modulus_mpa,gel_stiffening]' first_contact_n=0   # a rigid, aligned rig
#   braille-calibrate data=other_presses.json 'fit=[]' rig_file=shipped   # check the shipped gel on other presses
defaults:
  - calibrate_schema
  - _self_

out_dir: outputs/calibrate
data: null             # null: twin/assets/xense_gel_force.json
fit: [gel_modulus_mpa, gel_stiffening, rig_stiffness_n_per_mm, rig_tilt_deg, rig_contact_offset_mm]
# The rig that made the presses (twin.calibration.Rig; fitted when named in `fit`, never given to the sensor):
rig_stiffness_n_per_mm: null   # series stiffness of stage + force sensor + mounts (N/mm; null: rigid unless fitted)
rig_tilt_deg: 0.0              # misalignment of the indenter's face against the gel (start value when fitted)
rig_tilt_azimuth_deg: 0.0      # its axis in the gel plane (0: along the sensor's x, a square's side)
rig_contact_offset_mm: 0.0     # travel past the first-contact event before the first counted step
first_contact_n: 0.025         # the shipped rig stops its approach at |Fz| >= 0.025 N (the data's `source`)
rig_file: null                 # a gel_fit.json / calibration.json whose rig_* values replace the five above (shipped: ours)
weights: auto                  # std: residual / measured std (chi-square); relative: / force; auto: std if every press has one
name: calibrated
