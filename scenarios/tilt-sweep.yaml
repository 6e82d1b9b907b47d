# Recall and pose error against the view angle (0 = face-on .. 80 degrees), at 3 m, every layout.
name: tilt-sweep
description: View angle 0-80 degrees at 3 m, six layouts of 24-inch outer size, thesis camera.
seed: 12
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
    # elevation 90 - view angle
    pose.elevation_deg: [90.0, 80.0, 70.0, 60.0, 50.0, 40.0, 30.0, 20.0, 10.0]
  random:
    pose.azimuth_deg: {uniform: [0.0, 360.0]}
