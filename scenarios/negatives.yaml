# Frames with no marker at all (sea, deck, sky, clutter, random-texture panels, cast shadows,
# spray), for false positives per frame and per million candidate quads, by family and bits
# corrected, to set next to the families issue's theory (n * sum_{i<=k} C(nbits, i) / 2^nbits per quad, thesis
# Table 3.1, with and without the 4 rotations): see hamming_tradeoff.csv.
#
# Bits corrected per family stop where libapriltag's decode table gets large on the host:
# the full tagCustom48h12 family at 2 bits builds a 4.67 GB table (and cannot be built on the
# 32-bit camera at all), so the full family runs at 0 and 1 bits and the thesis's 4-code
# subset at 0..3; tag36h11 and tagStandard41h12 stop at 2 (3 bits: about 1.2 GB and 4.7 GB).
name: negatives
description: >-
  Frames without a marker (sea, deck, sky, clutter, random-texture panels, shadows, spray, varied sun and range):
  false positives by family and bits corrected, next to the theory.
seed: 17
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  marker: null
  # a worn non-skid deck with its landing markings (ring, lines, an "H"); the sea glints
  deck: {material: non-skid, markings: [circle, lines, H], wear: 0.2, rust: 0.03}
  pose: {range_m: 3.0, azimuth_deg: 180.0, elevation_deg: 60.0}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
layouts:
  - name: thesis-48h12-subset
    scene: {marker.array: thesis_48h12_24in}
    detector: {family: "tagCustom48h12[0-3]"}
    grid: {bits_corrected: [0, 1, 2, 3]}
  - name: tagCustom48h12-full
    scene: {marker.array: thesis_48h12_24in}
    detector: {family: tagCustom48h12}
    grid: {bits_corrected: [0, 1]}
  - name: thesis-24h13
    scene: {marker.array: thesis_24h13_24in}
    detector: {family: tagCustom24h13}
    grid: {bits_corrected: [0, 1, 2, 3]}
  - name: tag36h11
    scene: {marker.array: tag36h11_24in}
    detector: {family: tag36h11}
    grid: {bits_corrected: [0, 1, 2]}
  - name: tagStandard41h12
    scene: {marker.array: tagStandard41h12_24in}
    detector: {family: tagStandard41h12}
    grid: {bits_corrected: [0, 1, 2]}
  - name: aruco-4x4
    scene: {marker.array: aruco_grid_4x4_24in}
    detector: {detector: aruco, family: "aruco:DICT_4X4_50"}
    grid: {}
sweep:
  samples: 0          # no positive frames: this scenario is only about false detections
negatives:
  frames: 24
  scene: {marker: null}
  random:
    pose.range_m: {uniform: [0.5, 10.0]}
    pose.elevation_deg: {uniform: [10.0, 90.0]}
    pose.azimuth_deg: {uniform: [0.0, 360.0]}
    sun.elevation_deg: {uniform: [10.0, 85.0]}
    sun.azimuth_deg: {uniform: [0.0, 360.0]}
    deck.clutter: {choice: [0, 10, 40, 120]}
    deck.random_textures: {choice: [0, 0, 4, 12]}       # printed panels of random cells
    spray.density_m3: {choice: [0.0, 0.0, 5.0, 12.0]}   # up to 10 m away the view holds ~1200 m^3; 20000 drops at most
    shadow.cover_fraction: {choice: [0.0, 0.5]}
