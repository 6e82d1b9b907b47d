# The demo's layout comparison: the thesis's 24-inch recursive tagCustom48h12 array against a
# single 24-inch tag36h11 and a 24-inch ArUco 4x4 grid (OpenCV with sub-pixel corner
# refinement, its best practice), all of the same printed outer size, over the thesis's 1-5 m
# envelope through its camera, each detector also with the edge refit. Small on purpose (2 frames a range): the layout report then says
# "not decided" and how many frames would decide; `deckmark bench --plan` sizes a run that does.
name: layout-compare
description: Thesis 48h12 array vs tag36h11 vs ArUco 4x4 grid, 24-inch, 1-5 m, thesis camera.
seed: 21
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  marker: {array: thesis_48h12_24in}
  pose: {range_m: 3.0, azimuth_deg: 180.0, elevation_deg: 60.0}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
layouts:
  - name: thesis-48h12
    scene: {marker.array: thesis_48h12_24in}
    detector: {family: "tagCustom48h12[0-3]", bits_corrected: 2, nthreads: 4}
  - name: tag36h11
    scene: {marker.array: tag36h11_24in}
    detector: {family: tag36h11, bits_corrected: 2, nthreads: 4}
  - name: aruco-grid-4x4
    scene: {marker.array: aruco_grid_4x4_24in}
    detector: {detector: aruco, family: "aruco:DICT_4X4_50"}
sweep:
  grid:
    pose.range_m: [1.0, 2.0, 3.0, 4.0, 5.0]
  random:
    pose.azimuth_deg: {uniform: [0.0, 360.0]}
    pose.elevation_deg: {uniform: [50.0, 90.0]}
  samples: 2
negatives: {frames: 4, scene: {marker: null}, random: {pose.range_m: {uniform: [1.0, 5.0]}}}
# each detector as it is run in practice and with deckmark's sub-pixel edge refit as a second
# configuration (the report ranks each layout by its better one and lists both)
detectors: {grid: {corner_refinement: [none, edges]}}
armcost: {enabled: true, frames_per_config: 10}
