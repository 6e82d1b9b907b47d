"""Two detector settings on one rendered frame: what each finds, how many candidate quads it
examined, its host time and its corner error against the ground truth.

    .venv/bin/python examples/compare_settings.py [OUT]

A 160x120 frame of the 24-inch tag36h11 at 4 m (about 2 px a cell): libapriltag with the
thesis's quad_decimate 2 against full resolution (quad_decimate 1). The settings are
DetectorConfig fields, the names the command line (--quad-decimate) and scenarios use.
"""

import sys

import numpy as np

import deckmark as dm

out = sys.argv[1] if len(sys.argv) > 1 else "out/examples"
frame = dm.render_frame(dm.SCENARIOS_DIR / "render/thesis-faceon.yaml", out,
                        overrides={"camera.preset": "jevois-60deg", "camera.width_px": 160, "camera.height_px": 120,
                                   "marker.array": "tag36h11_24in", "pose.range_m": 4.0, "render.spp": 8})
truth = {(t["family"], t["id"]): np.asarray(t["corners_px"]) for t in frame.truth["tags"]}
print(f"range_m {frame.truth['range_m']:.2f}, px_per_cell {frame.truth['tags'][0]['px_per_cell']:.2f}")

base = dm.DetectorConfig(family="tag36h11", bits_corrected=1)
for config in (base, base.replace(quad_decimate=1.0)):
    with dm.make_detector(config) as detector:
        detector.detect(frame.image_u8)            # once to warm up; the second call is timed
        found = detector.detect(frame.image_u8)
    errors = [np.linalg.norm(d.corners_px - truth[(d.family, d.id)], axis=1).max()
              for d in found if (d.family, d.id) in truth]
    err = f"{max(errors):.3f}" if errors else "-"
    print(f"quad_decimate {config.quad_decimate:g}: found {[d.id for d in found]}, nquads {found.nquads}, "
          f"host_time_ms {1e3 * found.host_time_s:.2f}, corner_err_px {err}  (config {config.config_id[:8]})")
