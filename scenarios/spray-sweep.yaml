# Spray between the camera and the deck (droplets per cubic metre), with bits corrected swept:
# the recall gained by correcting bits under spray (the Hamming trade-off).
name: spray-sweep
description: Spray 0-500 drops/m^3 at 3 m, bits corrected 0-2 (AprilTag layouts), thesis camera.
seed: 13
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
    # the view between 0.3 m and the array holds about 38 m^3 at 3 m: 500 /m^3 is about 19,000 drops
    spray.density_m3: [0.0, 30.0, 100.0, 300.0, 500.0]
  random:
    pose.azimuth_deg: {uniform: [150.0, 210.0]}
  samples: 2
detectors:
  grid: {bits_corrected: [0, 1, 2]}
negatives: {frames: 4, scene: {marker: null}, random: {spray.density_m3: {choice: [0.0, 100.0, 500.0]}}}
