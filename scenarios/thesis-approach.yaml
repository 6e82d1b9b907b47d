# The thesis's landing procedure (Nicholson 2022, section 6.1.1): from a waypoint 3.5 m above
# and behind the deck, to an approach point 0.5 m above and behind, then the final descent to
# touchdown, with the camera pitched -45 degrees (section 5.1, line ~823), in sea states 0..6.
#
# Path points, (behind, above) the array centre in metres -> range_m, elevation_deg:
#   waypoint (3.5, 3.5) -> 4.950, 45.0; (2.5, 2.5) -> 3.536, 45.0; (1.5, 1.5) -> 2.121, 45.0;
#   approach point (0.5, 0.5) -> 0.707, 45.0; then the straight final descent toward the
#   camera's touchdown position, taken as (0.0, 0.15) (the mount of eq. 4.6 puts the camera
#   about 0.09 m below the vehicle's centre; landing gear height assumed): at 25/50/75/90 % of it
#   (0.375, 0.4125) -> 0.557, 47.7; (0.25, 0.325) -> 0.410, 52.4; (0.125, 0.2375) -> 0.268, 62.2;
#   (0.05, 0.185) -> 0.192, 74.9. The last frames overfill the view (minimum range).
#
# Sea states: 0 and 4..6 are the thesis's own model-scale conditions (render's
# motion.sea_state, from its Tables 6.1 and 5.2; their scaled amplitudes fall in WMO codes 0 and
# 4..7). The thesis tested no waves in states 1, 2 and 3: for them a regular wave at the middle
# of the WMO range (Table 5.1: 0.05, 0.30 and 0.875 m full scale) is Froude-scaled to the model
# (/ 25.9: 0.0019, 0.0116 and 0.0338 m) at Table 6.1's 0.333 Hz, with the deck response of
# Table 6.1's first row (0.15 m -> 0.469 deg roll, 3.96 deg pitch) scaled linearly with the
# amplitude: an assumption, stated here, not a thesis figure.
name: thesis-approach
description: >-
  The thesis's landing approach (Chapter 6): 3.5 m above and behind the deck, to 0.5 m, to
  touchdown, camera pitched -45 degrees, sea states 0..6, 24-inch tagCustom48h12 array.
seed: 61
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  marker: {array: thesis_48h12_24in}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
layouts:
  - name: thesis-48h12
    scene: {marker.array: thesis_48h12_24in}
    detector: {family: "tagCustom48h12[0-3]", bits_corrected: 2, nthreads: 4}
sweep:
  grid:
    motion:
      - {sea_state: 0}
      - {wave: {kind: regular, amplitude_m: 0.0019, frequency_hz: 0.333, roll_amplitude_deg: 0.0059, pitch_amplitude_deg: 0.050}}
      - {wave: {kind: regular, amplitude_m: 0.0116, frequency_hz: 0.333, roll_amplitude_deg: 0.036, pitch_amplitude_deg: 0.306}}
      - {wave: {kind: regular, amplitude_m: 0.0338, frequency_hz: 0.333, roll_amplitude_deg: 0.106, pitch_amplitude_deg: 0.892}}
      - {sea_state: 4}
      - {sea_state: 5}
      - {sea_state: 6}
    pose:
      - {range_m: 4.950, elevation_deg: 45.0, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
      - {range_m: 3.536, elevation_deg: 45.0, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
      - {range_m: 2.121, elevation_deg: 45.0, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
      - {range_m: 0.707, elevation_deg: 45.0, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
      - {range_m: 0.557, elevation_deg: 47.7, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
      - {range_m: 0.410, elevation_deg: 52.4, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
      - {range_m: 0.268, elevation_deg: 62.2, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
      - {range_m: 0.192, elevation_deg: 74.9, azimuth_deg: 180.0, camera_pitch_deg: -45.0}
  random:
    motion.time_s: {uniform: [0.0, 30.0]}
part_frames: 8   # one approach (the 8 path points of one sea state) per part, in order, for joint_tracked
pose_methods: [largest_tag, joint, joint_tracked]
armcost: {enabled: true, frames_per_config: 10, budget: "48hz,256mb"}
reference:
  thesis_claim: {max_range_m: 5.0, trans_err_m: 0.23, rot_err_deg: 5.0}
  # Thesis section 6.1.3: 15 landings in scaled sea states as high as six.
  thesis_landings: {successful: 15, highest_sea_state: 6}
