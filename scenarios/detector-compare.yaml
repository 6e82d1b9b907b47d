# Which detector to fly (issue 18): every detector deckmark runs, on the same rendered frames,
# through the thesis's camera (JeVois AR0135, 125-degree lens, 640x480), from 0.5 to 20 m, the
# view 0-60 degrees off the marker's normal (elevation 30-90 degrees, any azimuth), the sun
# anywhere from 20 to 80 degrees up, spray of 0, 0.5 or 1 drop per cubic metre in the air (the
# view at 17-20 m holds over 8,000 m^3, and the render draws at most 20,000 drops) and 0, 5 or 20
# drops on the camera's dome, each drawn per frame. Read it with `deckmark report detectors OUT`.
#
# - tag36h11, the one family every detector decodes: libapriltag 3.4.5 (as the thesis ran it,
#   decimate 2, and at decimate 1; on 1 and 4 threads), WPILib's AprilTag fork, OpenCV's own
#   AprilTag decoder (DICT_APRILTAG_36h11, sub-pixel corners), rapidtag (its
#   CORNER_REFINE_APRILTAG mode: its contour modes find nothing on rendered frames) and Napa.
# - the thesis's 24-inch recursive tagCustom48h12 array, which only libapriltag and Napa decode.
#
# Napa (napa-vision) is licensed PolyForm Noncommercial 1.0.0: free for noncommercial use only,
# so it is not installed with deckmark. This scenario needs `pip install 'deckmark[napa]'`;
# without it the plan stops before rendering and says so (drop the two napa layouts to run the
# rest). Host times are the bench's own timing of each detect call, all detectors in one run;
# run with `--workers 1` where they should not share the cores.
#
# Sized with `deckmark bench scenarios/detector-compare.yaml --plan` (2026-12-17, this
# project's 2 shared cores): 15 ranges x 20 samples = 300 frames per layout, 10 without a
# marker; 20 frames in every range bin (none under stats.MIN_FRAMES = 10), where the expected
# 95 % Clopper-Pearson width of a bin's recall is 45 points at p = 0.5 and 29 at p = 0.9;
# 3,100 frame x configuration pairs to score, 50 emulated A33 frames (5 libapriltag
# configurations x 10). The plan counts 2,110 renders (3 h 14 min at its 5.45 s a 16-spp frame),
# one per layout and frame; the bench renders each distinct frame once and every layout of one
# marker scores the same render, so 610 are rendered (2 markers x 300 + 10, about 55 min). The
# main verdict (longest reliable range among the tag36h11 detectors, the pick against another
# detector's best) is decided when the two reliable-range intervals part: a bin of 20 frames
# passes 0.95 at 19 or 20 detected, and on face-on frames (bench/speed/detect_compare_speed.py)
# the detectors' limits lie one to three range bins apart. Run end to end at `--frames 15
# --negatives 2` (32 renders, 5 libapriltag configurations emulated on the A33, 2 families);
# not yet run at full size.
name: detector-compare
description: Every detector on the same frames, tag36h11 and the thesis array, 0.5-20 m, tilt 0-60 deg, sun, spray.
seed: 1818
spp: 16
scene:
  camera: {preset: jevois-ar0135-125deg}
  marker: {array: tag36h11_24in}
  pose: {range_m: 3.0, azimuth_deg: 180.0, elevation_deg: 90.0}
  sun: {elevation_deg: 55.0, azimuth_deg: 135.0}
  spray: {near_m: 0.2}   # the spray volume starts 0.2 m from the lens (0.3 by default), so it fits at 0.5 m
layouts:
  - name: apriltag-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: apriltag, family: tag36h11, bits_corrected: 2}
    grid: {quad_decimate: [2.0, 1.0], nthreads: [1, 4]}
  - name: wpilib-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: wpilib, family: tag36h11, bits_corrected: 2, quad_decimate: 2.0}
  - name: aruco-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: aruco, family: DICT_APRILTAG_36h11}
  - name: rapidtag-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: rapidtag, family: DICT_APRILTAG_36h11,
               aruco_params: {cornerRefinementMethod: CORNER_REFINE_APRILTAG}}
  - name: napa-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: napa, family: tag36h11, bits_corrected: 2}
  - name: apriltag-thesis-48h12
    scene: {marker.array: thesis_48h12_24in}
    detector: {detector: apriltag, family: "tagCustom48h12[0-3]", bits_corrected: 2, nthreads: 4}
  - name: napa-thesis-48h12
    scene: {marker.array: thesis_48h12_24in}
    detector: {detector: napa, family: "tagCustom48h12[0-3]", bits_corrected: 2}
sweep:
  grid:
    pose.range_m: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0]
  random:
    pose.azimuth_deg: {uniform: [0.0, 360.0]}
    pose.elevation_deg: {uniform: [30.0, 90.0]}
    sun.elevation_deg: {uniform: [20.0, 80.0]}
    sun.azimuth_deg: {uniform: [0.0, 360.0]}
    spray.density_m3: {choice: [0.0, 0.5, 1.0]}
    spray.dome_drops: {choice: [0, 5, 20]}
  samples: 20
negatives:
  frames: 10
  scene: {marker: null}
  random:
    pose.range_m: {uniform: [0.5, 20.0]}
    pose.elevation_deg: {uniform: [30.0, 90.0]}
    spray.density_m3: {choice: [0.0, 0.5, 1.0]}
    spray.dome_drops: {choice: [0, 5, 20]}
pose_methods: [joint]
armcost: {enabled: true, frames_per_config: 10}
