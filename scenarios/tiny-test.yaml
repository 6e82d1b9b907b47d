# A tiny scenario for the end-to-end tests and a quick look: 160x120 renders at 16 samples per
# pixel of the single 24-inch tag36h11 face-on at 1 m (a cell is about 6 px) and at 8 m (a cell
# is 0.061 m * 98.5 px / 8 m = 0.75 px, under one pixel), two bits-corrected settings, and
# two frames without a marker.
name: tiny-test
description: 160x120, 16 spp, single tag36h11 face-on at 1 m and 8 m, two negatives.
seed: 3
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg, width_px: 160, height_px: 120}
  marker: {array: tag36h11_24in}
  pose: {range_m: 1.0, azimuth_deg: 180.0, elevation_deg: 90.0}
  sun: {elevation_deg: 60.0, azimuth_deg: 135.0}
layouts:
  - name: tag36h11
    scene: {marker.array: tag36h11_24in}
    detector: {family: tag36h11}
sweep:
  grid:
    pose.range_m: [1.0, 8.0]
  samples: 2
negatives:
  frames: 2
  scene: {marker: null}
detectors:
  grid: {bits_corrected: [0, 2]}
pose_methods: [largest_tag, joint]
part_frames: 2
