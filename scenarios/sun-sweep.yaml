# Sun elevation (low sun: long shadows, glare) and the print finish (matte or laminated gloss).
name: sun-sweep
description: Sun elevation 10-90 degrees, matte and gloss prints, at 3 m, thesis camera.
seed: 15
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  marker: {array: thesis_48h12_24in}
  pose: {range_m: 3.0, azimuth_deg: 180.0, elevation_deg: 60.0}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
layouts:
  - name: thesis-48h12
    scene: {marker.array: thesis_48h12_24in}
    detector: {family: "tagCustom48h12[0-3]", bits_corrected: 2}
  - name: thesis-24h13
    scene: {marker.array: thesis_24h13_24in}
    detector: {family: tagCustom24h13, bits_corrected: 2}
  - name: tag36h11
    scene: {marker.array: tag36h11_24in}
    detector: {family: tag36h11, bits_corrected: 2}
  - name: tagStandard41h12
    scene: {marker.array: tagStandard41h12_24in}
    detector: {family: tagStandard41h12, bits_corrected: 2}
  - name: aruco-grid-4x4
    scene: {marker.array: aruco_grid_4x4_24in}
    detector: {detector: aruco, family: "aruco:DICT_4X4_50"}
  - name: charuco-8x8
    scene: {marker.array: charuco_8x8_24in}
    detector: {detector: charuco, family: "aruco:DICT_4X4_50"}
sweep:
  grid:
    sun.elevation_deg: [10.0, 25.0, 40.0, 60.0, 90.0]
    marker.finish: [matte, gloss]
  random:
    sun.azimuth_deg: {uniform: [0.0, 360.0]}
