# Recall and pose error against range for every ready layout of the same 24-inch outer size,
# through the thesis's camera (JeVois AR0135, 125-degree lens, 640x480). At 640x480 a cell of the
# 48h12 array's outer tag (0.061 m) spans one pixel at about 24 m; the sweep stops at 16 m.
name: range-sweep
description: Recall and pose error vs range, 0.5-16 m, six layouts of 24-inch outer size, thesis camera.
seed: 11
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
    pose.range_m: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 16.0]
  random:
    pose.azimuth_deg: {uniform: [0.0, 360.0]}
    pose.elevation_deg: {uniform: [50.0, 90.0]}
negatives: {frames: 4, scene: {marker: null}, random: {pose.range_m: {uniform: [1.0, 10.0]}}}
armcost: {enabled: true, frames_per_config: 10}
