# Focal length / field of view / resolution: the thesis's 125-degree lens at three read-out
# sizes, the stock 60-degree JeVois lens and a generic 90-degree camera, over range.
name: lens-sweep
description: Lens and resolution (125/90/60-degree, 320x240-1280x960) over range 1-12 m.
seed: 16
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
  - name: tag36h11
    scene: {marker.array: tag36h11_24in}
    detector: {family: tag36h11, bits_corrected: 2}
sweep:
  grid:
    camera:
      - {preset: jevois-ar0135-125deg, width_px: 320, height_px: 240}
      - {preset: jevois-ar0135-125deg, width_px: 640, height_px: 480}
      - {preset: jevois-ar0135-125deg, width_px: 1280, height_px: 960}
      - {preset: jevois-60deg}
      - {preset: generic-640x480-90deg}
    pose.range_m: [1.0, 2.0, 4.0, 8.0, 12.0]
  random:
    pose.azimuth_deg: {uniform: [150.0, 210.0]}
