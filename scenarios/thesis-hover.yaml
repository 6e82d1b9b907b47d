# The thesis's hover tests (Nicholson 2022, section 5.3.2): the camera held 0.5 to 5 m from the
# 24-inch recursive tagCustom48h12 array (ids 0-3, bits corrected 2) while the model deck moves
# in each wave condition of its Table 5.2; compare the pose errors with its Table 5.3.
#
# The camera is pitched -45 degrees (thesis section 5.1, line ~823), so in hover it sits behind
# the array at 45 degrees elevation, looking at it. Deck motion is sampled at a random time in
# each condition (30 s of flight, like the thesis's 35 s averages).
name: thesis-hover
description: >-
  Hover 0.5-5 m behind and above the 24-inch tagCustom48h12 array (ids 0-3, 2 bits corrected),
  deck moving in each wave condition of thesis Table 5.2; pose errors to compare with Table 5.3.
seed: 52
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  marker: {array: thesis_48h12_24in}
  pose: {range_m: 2.0, azimuth_deg: 180.0, elevation_deg: 45.0}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
layouts:
  - name: thesis-48h12
    scene: {marker.array: thesis_48h12_24in}
    # the thesis kept 4 of the 42,211 codes so the bits-2 decode table fits the camera (its 3.2.2)
    detector: {family: "tagCustom48h12[0-3]", bits_corrected: 2, nthreads: 4}
sweep:
  grid:
    pose.range_m: [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]
    # Thesis Table 5.2 (line ~953), model scale: wave amplitude and frequency, and the deck's
    # measured roll and pitch amplitudes; irregular rows give the dominant mode only.
    motion.wave:
      - null
      - {kind: regular, amplitude_m: 0.06, frequency_hz: 0.660, roll_amplitude_deg: 0.75, pitch_amplitude_deg: 1.74}
      - {kind: regular, amplitude_m: 0.12, frequency_hz: 0.500, roll_amplitude_deg: 0.64, pitch_amplitude_deg: 5.47}
      - {kind: regular, amplitude_m: 0.18, frequency_hz: 0.400, roll_amplitude_deg: 0.59, pitch_amplitude_deg: 5.91}
      - {kind: regular, amplitude_m: 0.24, frequency_hz: 0.500, roll_amplitude_deg: 0.87, pitch_amplitude_deg: 6.54}
      - {kind: irregular, amplitude_m: 0.22, frequency_hz: 0.315, roll_amplitude_deg: 0.61, pitch_amplitude_deg: 4.48}
      - {kind: irregular, amplitude_m: 0.33, frequency_hz: 0.281, roll_amplitude_deg: 0.91, pitch_amplitude_deg: 6.53}
  random:
    motion.time_s: {uniform: [0.0, 30.0]}
  samples: 1
negatives:
  frames: 6
  scene: {marker: null}
  random:
    pose.range_m: {uniform: [0.5, 5.0]}
    motion.time_s: {uniform: [0.0, 30.0]}
pose_methods: [largest_tag, joint]
armcost: {enabled: true, frames_per_config: 10, budget: "48hz,256mb"}
reference:
  # Thesis Table 5.3 (line ~1008): mean and standard deviation of the UKF's relative deck pose
  # error over 35 s of each hover, by wave amplitude (model scale, m). These are the filtered
  # estimates of the whole system (vision + IMU), measured against motion capture.
  thesis_table_5_3:
    - {amplitude_m: 0.00, pos_err_mean_m: 0.083, pos_err_sd_m: 0.0057, rot_err_mean_deg: 1.832, rot_err_sd_deg: 0.2090}
    - {amplitude_m: 0.06, pos_err_mean_m: 0.158, pos_err_sd_m: 0.0080, rot_err_mean_deg: 1.833, rot_err_sd_deg: 0.3735}
    - {amplitude_m: 0.12, pos_err_mean_m: 0.147, pos_err_sd_m: 0.0088, rot_err_mean_deg: 2.312, rot_err_sd_deg: 0.5123}
    - {amplitude_m: 0.18, pos_err_mean_m: 0.114, pos_err_sd_m: 0.0137, rot_err_mean_deg: 2.314, rot_err_sd_deg: 0.5339}
    - {amplitude_m: 0.24, pos_err_mean_m: 0.113, pos_err_sd_m: 0.0164, rot_err_mean_deg: 3.137, rot_err_sd_deg: 0.7270}
    - {amplitude_m: 0.22, pos_err_mean_m: 0.234, pos_err_sd_m: 0.0096, rot_err_mean_deg: 1.966, rot_err_sd_deg: 0.3434}
    - {amplitude_m: 0.33, pos_err_mean_m: 0.092, pos_err_sd_m: 0.0163, rot_err_mean_deg: 2.393, rot_err_sd_deg: 0.4754}
  # Thesis conclusion (line ~1121): error under 23 cm and 5 degrees within 5 m.
  thesis_claim: {max_range_m: 5.0, trans_err_m: 0.23, rot_err_deg: 5.0}
