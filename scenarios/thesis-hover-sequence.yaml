# The thesis's hover tests as image sequences (Nicholson 2022, section 5.3.2, Table 5.3):
# 30 s hovering with the camera 2 m from the 24-inch tagCustom48h12 array at 45 degrees
# (the mount of eqs. 4.6-4.7 looks 45 degrees down), over the deck in each wave condition of
# Table 5.2, the chapter-4 UKF fusing the largest tag's pose with the 200 Hz IMU.
#
# Run:  deckmark sequence scenarios/thesis-hover-sequence.yaml -o OUT
#
# Differences from the thesis, on purpose: frames every 12th of the camera's 48 Hz (4 Hz
# measurements; the thesis's filter had 48), so that the seven sequences (7 x 121 frames) fit
# in under 30 minutes on 2 cores: chosen from CPU time (1.74-3.53 CPU s a frame in the landing
# run, 2.3-2.8 in bench/speed/sequence_cost.py; at 6 Hz, 7 x 181 frames, 47-69 CPU-minutes
# left no margin), then run: 25 min 45 s of wall time and 41 CPU-minutes (commit 54d0b11,
# 640x480, 16 spp, load 0.6-2.5, nothing else rendering; README, "Landing approaches as image
# sequences"). Also: 30 s, not its 35 s
# averages; sway (x, y, z and yaw) from deckmark's stated model (bench/sequence/trajectory.py
# Sway), as the thesis did not characterise its vehicle's.
name: thesis-hover-sequence
description: >-
  30 s hovers 2 m from the 24-inch tagCustom48h12 array (45 deg), each Table 5.2 wave
  condition, largest-tag pose fused with the IMU by the thesis's UKF; Table 5.3 like-for-like.
seed: 53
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
  kind: hover
  duration_s: 30.0
  # the vehicle (IMU) so that the camera, 0.094 m ahead and 0.088 m below it (eq. 4.6),
  # sits 2 m from the array centre at 45 degrees elevation
  point_m: [-1.508, 0.0, -1.503]
  stride: 12
  sway: {sigma_m: [0.04, 0.04, 0.02], band_hz: [0.05, 0.5], components: 8, sigma_yaw_deg: 1.0}
conditions: ["5.2:0", "5.2:1", "5.2:2", "5.2:3", "5.2:4", "5.2:5", "5.2:6"]
part_frames: 48
