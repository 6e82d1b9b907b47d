# The hover view through sea spray: about 300 drops per cubic metre (median 1.5 mm) between the
# camera and the deck, and a few drops on the camera's dome.
name: thesis-hover-spray
seed: 3
camera: {preset: jevois-ar0135-125deg}
marker: {array: thesis_48h12_24in}
pose: {range_m: 3.0, azimuth_deg: 180, elevation_deg: 45, camera_pitch_deg: -45}
sun: {elevation_deg: 55, azimuth_deg: 135}
spray: {density_m3: 300, diameter_median_m: 1.5mm, near_m: 0.3, dome_drops: 4, dome_drop_radius_px: 25}
render: {spp: 16, max_depth: 6}
