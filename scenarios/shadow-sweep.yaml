# A cast shadow (e.g. the vehicle's) across part of the array, with bits corrected swept.
name: shadow-sweep
description: Cast shadow over 0-100 % of the array width at 3 m, bits corrected 0-2, thesis camera.
seed: 14
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  marker: {array: thesis_48h12_24in}
  pose: {range_m: 3.0, azimuth_deg: 180.0, elevation_deg: 60.0}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
layouts:
  - name: thesis-48h12
    scene: {marker.array: thesis_48h12_24in}
    detector: {family: "tagCustom48h12[0-3]"}
  - name: thesis-24h13
    scene: {marker.array: thesis_24h13_24in}
    detector: {family: tagCustom24h13}
  - name: tag36h11
    scene: {marker.array: tag36h11_24in}
    detector: {family: tag36h11}
  - name: tagStandard41h12
    scene: {marker.array: tagStandard41h12_24in}
    detector: {family: tagStandard41h12}
  - name: aruco-grid-4x4
    scene: {marker.array: aruco_grid_4x4_24in}
    detector: {detector: aruco, family: "aruco:DICT_4X4_50"}
    grid: {}
  - name: charuco-8x8
    scene: {marker.array: charuco_8x8_24in}
    detector: {detector: charuco, family: "aruco:DICT_4X4_50"}
    grid: {}
sweep:
  grid:
    shadow.cover_fraction: [0.0, 0.25, 0.5, 0.75, 1.0]
  random:
    shadow.from_azimuth_deg: {uniform: [0.0, 360.0]}
    pose.azimuth_deg: {uniform: [150.0, 210.0]}
  samples: 2
overrides:
  shadow.size_m: [1.2, 1.2]
  shadow.height_m: 1.0
detectors:
  grid: {bits_corrected: [0, 1, 2]}
