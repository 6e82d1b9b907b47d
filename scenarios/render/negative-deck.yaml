# A negative frame for false-positive tests: deck with clutter, sea, sky, a cast shadow and
# spray, and no marker. The sun is ahead of the camera, so the water glints in view (the
# maritime camera's worst case for exposure and false positives).
name: negative-deck
seed: 7
camera: {preset: jevois-ar0135-125deg}
marker: null
deck: {clutter: 25, material: non-skid, markings: [circle, lines, H], wear: 0.2, rust: 0.05}
pose: {range_m: 3.0, azimuth_deg: 180, elevation_deg: 45, camera_pitch_deg: -45}
sun: {elevation_deg: 35, azimuth_deg: 20}
shadow: {size_m: [1.0, 1.0], height_m: 1.0, cover_fraction: 0.5}
spray: {density_m3: 100}
render: {spp: 16}
