# The hover view in haze: 20 m meteorological visibility (sigma_t = 3.912 / 20 m). Koschmieder's
# law per pixel (the default haze.model) keeps the frame free of the volume path tracer's noise;
# haze.model: volume path-traces the medium (the reference: its Monte Carlo noise, at 640x480 in
# this fog, 15 times the sensor's at 16 spp and 7.9 times at 64: bench/speed/render_speed.py).
name: thesis-hover-haze
seed: 5
camera: {preset: jevois-ar0135-125deg}
marker: {array: thesis_48h12_24in}
pose: {range_m: 3.0, azimuth_deg: 180, elevation_deg: 45, camera_pitch_deg: -45}
sun: {elevation_deg: 55, azimuth_deg: 135}
haze: {visibility_m: 20, albedo: 0.8, layer_height_m: 10, model: koschmieder}
render: {spp: 16}
