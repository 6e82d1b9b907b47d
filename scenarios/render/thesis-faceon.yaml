# The ground-truth check: the thesis's 24-inch recursive tagCustom48h12 array (ids 0-3, its
# Figure 3.4) face-on at 2 m, JeVois AR0135 with the 125-degree lens (thesis Table 3.2,
# distortion on), no sensor noise. The camera is turned so the image's x and y are the print's.
name: thesis-faceon
seed: 1
camera: {preset: jevois-ar0135-125deg}
sensor: {noise: false}
marker: {array: thesis_48h12_24in}
pose: {range_m: 2.0, azimuth_deg: 180, elevation_deg: 90, camera_yaw_deg: -90}
sun: {elevation_deg: 60, azimuth_deg: 135}
render: {spp: 16}
