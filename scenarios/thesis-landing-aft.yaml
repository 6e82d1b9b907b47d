# The thesis's landings (Nicholson 2022, chapter 6, Table 6.1) as in thesis-landing.yaml, but
# touching down half a metre aft of the array's centre (trajectory.touchdown_point_m), with
# the same approach: 3.5 m out along the camera's 45 degree line from the touchdown point.
# Landing on the centre, the camera (looking ahead and down, eqs. 4.6-4.7) has the array
# behind its view for the last 0.26 m and the filter coasts 3.3 s on the IMU; from aft of it
# the centre stays in the image to touchdown, as the thesis's "the smallest marker in the
# AprilTag array was still detected after touchdown" (Figure 6.9's text) suggests its vehicle
# did. deckmark's choice of 0.5 m: the thesis gives no touchdown point.
#
# Run:  deckmark sequence scenarios/thesis-landing-aft.yaml -o OUT
name: thesis-landing-aft
description: >-
  Tau-guided descents (tau dot 0.4, 10 s) from 3.5 m to touchdown 0.5 m aft of the array's centre on the moving deck in each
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
  start_m: [-2.975, 0.0, -2.475]
  touchdown_point_m: [-0.5, 0.0]
  touchdown_height_m: 0.2
  stride: 4
  sway: {sigma_m: [0.04, 0.04, 0.02], band_hz: [0.05, 0.5], components: 8, sigma_yaw_deg: 1.0}
conditions: ["6.1:0", "6.1:1", "6.1:2", "6.1:3", "6.1:4", "6.1:5", "6.1:6"]
part_frames: 24
