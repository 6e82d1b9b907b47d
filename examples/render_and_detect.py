"""Render one frame of a tag with Mitsuba 3, detect it with libapriltag, and compare both the
corners and the array pose with the frame's exact ground truth.

    .venv/bin/python examples/render_and_detect.py [OUT]

A 160x120 frame at 8 samples per pixel of the 24-inch tag36h11 face-on at 1.5 m; a few seconds.
The frame is kept in OUT/frames/ (default out/examples), so a second run renders nothing.
"""

import sys

import numpy as np

import deckmark as dm
from deckmark.frames import rotation_angle_rad

out = sys.argv[1] if len(sys.argv) > 1 else "out/examples"
frame = dm.render_frame(dm.SCENARIOS_DIR / "render/thesis-faceon.yaml", out,
                        overrides={"camera.preset": "jevois-60deg", "camera.width_px": 160, "camera.height_px": 120,
                                   "marker.array": "tag36h11_24in", "pose.range_m": 1.5, "render.spp": 8})
print(f"rendered {frame.image_u8.shape[1]}x{frame.image_u8.shape[0]}, range_m {frame.truth['range_m']:.3f}, "
      f"{frame.truth['tags'][0]['px_per_cell']:.1f} px a cell")

found = dm.detect(frame.image_u8, family="tag36h11", bits_corrected=1)
truth = {(t["family"], t["id"]): np.asarray(t["corners_px"]) for t in frame.truth["tags"]}
for d in found:
    corners = truth.get((d.family, d.id))
    if corners is None:
        print(f"{d.family} id {d.id}: not on the marker (a false detection)")
        continue
    err = np.linalg.norm(d.corners_px - corners, axis=1).max()
    print(f"{d.family} id {d.id}: hamming {d.hamming}, side_px {d.side_px:.1f}, corner_err_px {err:.3f}")

pose = dm.estimate_pose(found, frame.array, frame.camera, method="joint")
if pose is None:
    sys.exit("no pose: no tag of the array was found")
T_true = np.asarray(frame.truth["T_cam_array"])
range_m = float(np.linalg.norm(pose.T_cam_array[:3, 3]))
trans_err_m = float(np.linalg.norm(pose.T_cam_array[:3, 3] - T_true[:3, 3]))
rot_err_deg = float(np.degrees(rotation_angle_rad(pose.T_cam_array[:3, :3] @ T_true[:3, :3].T)))
print(f"pose: range_m {range_m:.4f}, trans_err_m {trans_err_m:.4f}, rot_err_deg {rot_err_deg:.3f}, "
      f"reproj_err_px {pose.reproj_err_px:.3f}")
