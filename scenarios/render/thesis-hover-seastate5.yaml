# The hover view with the deck moving in sea state 5: thesis Table 6.1's last row, the
# quartering regular wave the thesis calls "a scaled sea state of five" (0.15 m at 0.5 Hz on
# the model; deck roll 3.06 deg, pitch 6.05 deg), at t = 0.4 s, read out by a rolling
# shutter (30 us per row: the deck moves during the 14 ms readout).
name: thesis-hover-seastate5
seed: 6
camera: {preset: jevois-ar0135-125deg}
sensor: {shutter: rolling, line_time_s: 30.0e-6}
marker: {array: thesis_48h12_24in}
pose: {range_m: 3.0, azimuth_deg: 180, elevation_deg: 45, camera_pitch_deg: -45}
motion: {sea_state: 5, time_s: 0.4}
sun: {elevation_deg: 55, azimuth_deg: 135}
deck: {material: non-skid, markings: [circle, lines], wear: 0.15}   # a working deck, its paint worn
render: {spp: 16}
