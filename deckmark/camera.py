"""The geometric camera model shared by render, bench and reports.

A pinhole camera with OpenCV's Brown-Conrady distortion (k1, k2, p1, p2, k3) in OpenCV's
frame (x right, y down, z forward) and pixel convention (pixel (0, 0) is the centre of the
top-left pixel). The renderer traces rays through exactly this model and the bench
undistorts detected corners with it, so both sides agree by construction.

The sensor (exposure, gain, noise, quantization) is not geometry and lives in
``deckmark.render``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DeckmarkError
from .store import read_mapping


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics (pixels) and distortion of one camera at one resolution.

    Parameters
    ----------
    name : str
        What the camera is (``"jevois-ar0135-125deg"``).
    width_px, height_px : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels, OpenCV convention.
    k1, k2, p1, p2, k3 : float
        Brown-Conrady coefficients, OpenCV's order and meaning (dimensionless).
    """

    name: str
    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value <= 0:
                raise DeckmarkError(f"expected a positive whole number of pixels, got {value!r}",
                                    source=f"camera {self.name}", field=name)
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DeckmarkError(f"expected a positive focal length in pixels, got {value!r}",
                                    source=f"camera {self.name}", field=name)
        for name in ("cx", "cy", "k1", "k2", "p1", "p2", "k3"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise DeckmarkError(f"expected a finite number, got {value!r}",
                                    source=f"camera {self.name}", field=name)

    # -- matrices -------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """Distortion vector in OpenCV's order (k1, k2, p1, p2, k3)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    @property
    def fold_radius(self) -> float:
        """Undistorted normalized radius where the radial polynomial turns back (``inf`` if never).

        Beyond it r_d(r) = r (1 + k1 r^2 + k2 r^4 + k3 r^6) decreases, so a distorted position
        no longer has a unique ray: the calibration is not valid there. The thesis's 125-degree
        calibration (Table 3.2) folds at r = 1.286 (52 degrees off axis), which maps to a
        distorted radius of 0.798, inside its 640-pixel-wide image: the left edge lies at
        (cx + 0.5) / fx = 0.842 from the principal point and every corner 0.96 or more
        (computed from the preset's coefficients). Searched up to 89 degrees off axis.
        """
        # dr_d/dr = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3 with s = r^2; its smallest positive root.
        coefficients = [7.0 * self.k3, 5.0 * self.k2, 3.0 * self.k1, 1.0]
        while coefficients and coefficients[0] == 0.0:
            coefficients.pop(0)
        s_max = math.tan(math.radians(89.0)) ** 2
        roots = np.roots(coefficients) if len(coefficients) > 1 else np.array([])
        real = [r.real for r in roots if abs(r.imag) < 1e-12 and 0.0 < r.real <= s_max]
        return math.sqrt(min(real)) if real else math.inf

    @property
    def fov_x_rad(self) -> float:
        """Horizontal field of view of the undistorted pinhole (radians)."""
        return 2.0 * math.atan(self.width_px / (2.0 * self.fx))

    @property
    def fov_y_rad(self) -> float:
        return 2.0 * math.atan(self.height_px / (2.0 * self.fy))

    # -- projection -----------------------------------------------------------------------
    def distort_normalized(self, xn: np.ndarray, yn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply the distortion to normalized image coordinates (x/z, y/z)."""
        r2 = xn * xn + yn * yn
        radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
        xd = xn * radial + 2.0 * self.p1 * xn * yn + self.p2 * (r2 + 2.0 * xn * xn)
        yd = yn * radial + self.p1 * (r2 + 2.0 * yn * yn) + 2.0 * self.p2 * xn * yn
        return xd, yd

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pixel positions (N, 2) of points (N, 3) in the camera frame, distortion applied.

        Points at or behind the camera (z <= 0) give NaN.
        """
        p = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(p[:, 2] > 0, p[:, 2], np.nan)
            xd, yd = self.distort_normalized(p[:, 0] / z, p[:, 1] / z)
        return np.stack([self.fx * xd + self.cx, self.fy * yd + self.cy], axis=1)

    def undistort_pixels(self, pixels: np.ndarray, *, iterations: int = 50) -> np.ndarray:
        """Normalized undistorted coordinates (N, 2) of distorted pixel positions (N, 2).

        Inverts the distortion by fixed-point iteration (OpenCV's method), run to
        convergence rather than OpenCV's default 5 iterations, since wide lenses such as the
        thesis's 125-degree M12 need more near the image corners.
        """
        uv = np.asarray(pixels, dtype=float).reshape(-1, 2)
        xd = (uv[:, 0] - self.cx) / self.fx
        yd = (uv[:, 1] - self.cy) / self.fy
        x, y = xd.copy(), yd.copy()
        if not self.has_distortion:
            return np.stack([x, y], axis=1)
        for _ in range(iterations):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
            dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
            dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
            x_new, y_new = (xd - dx) / radial, (yd - dy) / radial
            converged = np.allclose(x_new, x, atol=1e-12, rtol=0) and np.allclose(y_new, y, atol=1e-12, rtol=0)
            x, y = x_new, y_new
            if converged:
                break
        return np.stack([x, y], axis=1)

    def undistort_to_pixels(self, pixels: np.ndarray) -> np.ndarray:
        """Undistorted pixel positions (N, 2) in the same K (distortion removed)."""
        n = self.undistort_pixels(pixels)
        return np.stack([self.fx * n[:, 0] + self.cx, self.fy * n[:, 1] + self.cy], axis=1)

    def in_image(self, pixels: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Whether each pixel position lies inside the image (the pixel-centre convention)."""
        uv = np.asarray(pixels, dtype=float).reshape(-1, 2)
        lo, hi_u, hi_v = -0.5 + margin_px, self.width_px - 0.5 - margin_px, self.height_px - 0.5 - margin_px
        with np.errstate(invalid="ignore"):
            return (uv[:, 0] >= lo) & (uv[:, 0] <= hi_u) & (uv[:, 1] >= lo) & (uv[:, 1] <= hi_v)

    # -- variants -------------------------------------------------------------------------
    def scaled(self, width_px: int, height_px: int) -> "CameraModel":
        """The same lens on a sensor read out at another resolution (same aspect ratio assumed).

        Focal lengths scale with the resolution; the principal point scales about the
        image's outer edge (OpenCV convention: c' = (c + 0.5) * s - 0.5).
        """
        sx, sy = width_px / self.width_px, height_px / self.height_px
        return replace(self, width_px=int(width_px), height_px=int(height_px), fx=self.fx * sx,
                       fy=self.fy * sy, cx=(self.cx + 0.5) * sx - 0.5, cy=(self.cy + 0.5) * sy - 0.5)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str | None = None) -> "CameraModel":
        """Build from a mapping of the field names; ``fov_x_deg`` may stand for fx and fy.

        A mapping that gives both ``fov_x_deg`` and ``fx`` must agree within 0.1 %.
        """
        source = source or "camera"
        if not isinstance(data, dict):
            raise DeckmarkError(f"expected a mapping of camera fields, got {type(data).__name__}", source=source)
        known = {f.name for f in fields(cls)} | {"fov_x_deg"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DeckmarkError(f"unknown field(s) {unknown}; expected some of {sorted(known)}",
                                source=source, field=unknown[0])
        values = dict(data)
        for required in ("width_px", "height_px"):
            if required not in values:
                raise DeckmarkError("missing; expected the image size in pixels", source=source, field=required)
            _check_pixels(values[required], source, required)
        if "name" in values and not isinstance(values["name"], str):
            raise DeckmarkError(f"expected a camera name (text), got {values['name']!r}", source=source, field="name")
        fov = values.pop("fov_x_deg", None)
        if fov is not None:
            if isinstance(fov, bool) or not (isinstance(fov, (int, float)) and 0 < fov < 180):
                raise DeckmarkError(f"expected a field of view between 0 and 180 degrees, got {fov!r}",
                                    source=source, field="fov_x_deg")
            f_from_fov = values["width_px"] / (2.0 * math.tan(math.radians(fov) / 2.0))
            if "fx" in values and not _is_number(values["fx"]):
                raise DeckmarkError(f"expected a positive focal length in pixels, got {values['fx']!r}",
                                    source=source, field="fx")
            if "fx" in values and abs(values["fx"] - f_from_fov) > 1e-3 * f_from_fov:
                raise DeckmarkError(f"fov_x_deg {fov} implies fx = {f_from_fov:.2f} px but fx is {values['fx']}; "
                                    "give one of them, or make them agree", source=source, field="fx")
            values.setdefault("fx", f_from_fov)
            values.setdefault("fy", values["fx"])
        for required in ("fx", "fy"):
            if required not in values:
                raise DeckmarkError("missing; give fx and fy in pixels, or fov_x_deg", source=source, field=required)
        values.setdefault("cx", values["width_px"] / 2.0 - 0.5)
        values.setdefault("cy", values["height_px"] / 2.0 - 0.5)
        values.setdefault("name", Path(source).stem if source != "camera" else "camera")
        try:
            return cls(**values)
        except DeckmarkError as exc:
            if source == "camera":
                raise
            raise DeckmarkError(exc.message, source=source, field=exc.field) from None  # name the file


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _check_pixels(value: Any, source: str, field: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise DeckmarkError(f"expected a positive whole number of pixels, got {value!r}", source=source, field=field)


def camera_from_fov(name: str, width_px: int, height_px: int, fov_x_deg: float, **distortion: float) -> CameraModel:
    """A camera with square pixels, the principal point at the image centre and a horizontal FOV (degrees)."""
    return CameraModel.from_dict({"name": name, "width_px": width_px, "height_px": height_px,
                                  "fov_x_deg": fov_x_deg, **distortion})


# Thesis Table 3.2 (JeVois A33 with the OnSemi AR0135 and an M12 125-degree lens, 640x480),
# with its middle rows restored: printed f_y 331.1 and p_x 393.3 are swapped (ARCHITECTURE.md:
# a 640-px-wide principal point sits near 320, and square pixels give f_y close to f_x).
JEVOIS_AR0135_125DEG = CameraModel(
    name="jevois-ar0135-125deg", width_px=640, height_px=480,
    fx=393.9, fy=393.3, cx=331.1, cy=256.0,
    k1=-4.28e-1, k2=2.15e-1, p1=-3.66e-3, p2=-9.51e-4, k3=-5.74e-2,
)

# The stock JeVois A33 lens is sold as a 60-degree (horizontal) lens; its distortion is small
# and not published, so this preset is an undistorted pinhole of that field of view.
JEVOIS_60DEG = camera_from_fov("jevois-60deg", 640, 480, 60.0)

GENERIC_640x480_90DEG = camera_from_fov("generic-640x480-90deg", 640, 480, 90.0)

PRESETS: dict[str, CameraModel] = {c.name: c for c in (JEVOIS_AR0135_125DEG, JEVOIS_60DEG, GENERIC_640x480_90DEG)}


def load_camera(name_or_path: str | Path) -> CameraModel:
    """A preset by name, or a YAML/JSON camera file (fields of :class:`CameraModel`).

    A file may also say ``preset: NAME`` and override fields, or ``width_px``/``height_px``
    with a preset to rescale it.
    """
    text = str(name_or_path)
    if text in PRESETS:
        return PRESETS[text]
    if not Path(text).is_file():
        raise DeckmarkError(f"no such camera file or preset; presets are {sorted(PRESETS)}", source=text)
    data = read_mapping(text, what="camera")
    if "preset" in data:
        preset = data.pop("preset")
        if not isinstance(preset, str) or preset not in PRESETS:
            raise DeckmarkError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}",
                                source=text, field="preset")
        base = PRESETS[preset]
        size = (data.pop("width_px", base.width_px), data.pop("height_px", base.height_px))
        for field, value in zip(("width_px", "height_px"), size):
            _check_pixels(value, text, field)
        if size != (base.width_px, base.height_px):
            base = base.scaled(*size)
        merged = {**base.to_dict(), **data}
        return CameraModel.from_dict(merged, source=text)
    return CameraModel.from_dict(data, source=text)
