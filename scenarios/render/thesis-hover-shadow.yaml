# The hover view with a cast shadow across half the array: a 1 m x 1 m occluder (the vehicle)
# 1 m above the deck between the sun and the array.
name: thesis-hover-shadow
seed: 4
camera: {preset: jevois-ar0135-125deg}
marker: {array: thesis_48h12_24in}
pose: {range_m: 3.0, azimuth_deg: 180, elevation_deg: 45, camera_pitch_deg: -45}
sun: {elevation_deg: 55, azimuth_deg: 135}
shadow: {size_m: [1.0, 1.0], height_m: 1.0, cover_fraction: 0.5, from_azimuth_deg: 90}
render: {spp: 16}
