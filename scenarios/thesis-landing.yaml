# The thesis's landings as image sequences (Nicholson 2022, chapter 6, Table 6.1): a
# tau-guided descent with constant tau dot (its reference [7]) from 3.5 m out along the
# camera's 45 degree line to touchdown on the moving deck, in each Table 6.1 wave condition,
# the chapter-4 UKF fusing the largest tag's pose with the 200 Hz IMU. Near touchdown the
# array leaves the frame and the outer tag gives way to the inner ones: the per-frame table
# and the summary say when the estimate lost lock and how far it drifted.
#
# Run:  deckmark sequence scenarios/thesis-landing.yaml -o OUT
#
# deckmark's choices where the thesis gives none: tau dot 0.4 (in (0, 0.5): zero speed and
# zero deceleration at touchdown), 10 s from the start point, the IMU 0.2 m above the deck at
# touchdown, frames every 4th of 48 Hz (12 Hz measurements).
name: thesis-landing
description: >-
  Tau-guided descents (tau dot 0.4, 10 s) from 3.5 m to touchdown on the moving deck in each
  Table 6.1 wave condition; the thesis's UKF on the largest tag's pose and the IMU.
seed: 61
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  # Mitsuba's path, as the README's runs of this scenario were measured (deckpath, the default
  # under this sky, costs 1.15-1.6x a frame at a fixed 16 spp for its lower noise)
  render: {integrator: path}
  marker: {array: thesis_48h12_24in}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
detector: {family: "tagCustom48h12[0-3]", bits_corrected: 2, nthreads: 2}
pose_method: largest_tag
trajectory:
  kind: tau
  duration_s: 10.0
  tau_dot: 0.4
  start_m: [-2.475, 0.0, -2.475]
  touchdown_height_m: 0.2
  stride: 4
  sway: {sigma_m: [0.04, 0.04, 0.02], band_hz: [0.05, 0.5], components: 8, sigma_yaw_deg: 1.0}
conditions: ["6.1:0", "6.1:1", "6.1:2", "6.1:3", "6.1:4", "6.1:5", "6.1:6"]
part_frames: 24
