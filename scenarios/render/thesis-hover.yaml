# The thesis hover view (section 5.3.2): behind the deck, camera pitched -45 degrees (thesis
# eq. 4.7 and section 4.1), 3 m from the 24-inch tagCustom48h12 array, AR0135 125-degree lens.
name: thesis-hover
seed: 2
camera: {preset: jevois-ar0135-125deg}
marker: {array: thesis_48h12_24in}
pose: {range_m: 3.0, azimuth_deg: 180, elevation_deg: 45, camera_pitch_deg: -45}
sun: {elevation_deg: 55, azimuth_deg: 135}
render: {spp: 16}
