# The detector comparison's CI scenario: the detector-compare set-up cut to 160x120 renders at
# 8 samples per pixel of the 24-inch tag36h11 face-on-ish at 1, 2 and 4 m (its border spans
# about 48, 24 and 12 px), two frames a range and two frames without a marker, seen by
# libapriltag, OpenCV's own AprilTag decoder, WPILib's AprilTag and rapidtag (in its
# CORNER_REFINE_APRILTAG mode: its contour modes find nothing on rendered frames). Every
# layout shows the same marker, so the four detectors score the same six rendered frames.
# Far too few frames for a decided verdict: it exercises `deckmark report detectors`.
name: detector-compare-tiny
description: 160x120, 8 spp, tag36h11 at 1-4 m through four detectors on the same frames.
seed: 18
spp: 8
scene:
  camera: {preset: jevois-ar0135-125deg, width_px: 160, height_px: 120}
  marker: {array: tag36h11_24in}
  pose: {range_m: 1.0, azimuth_deg: 180.0, elevation_deg: 90.0}
  sun: {elevation_deg: 60.0, azimuth_deg: 135.0}
layouts:
  - name: apriltag-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: apriltag, family: tag36h11, bits_corrected: 2, quad_decimate: 1.0}
  - name: aruco-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: aruco, family: DICT_APRILTAG_36h11}
  - name: wpilib-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: wpilib, family: tag36h11, bits_corrected: 2, quad_decimate: 1.0}
  - name: rapidtag-36h11
    scene: {marker.array: tag36h11_24in}
    detector: {detector: rapidtag, family: DICT_APRILTAG_36h11,
               aruco_params: {cornerRefinementMethod: CORNER_REFINE_APRILTAG}}
sweep:
  grid:
    pose.range_m: [1.0, 2.0, 4.0]
  random:
    pose.elevation_deg: {uniform: [75.0, 90.0]}
  samples: 2
negatives:
  frames: 2
  scene: {marker: null}
pose_methods: [joint]
part_frames: 4
