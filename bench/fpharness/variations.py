"""Cheap image-space variations: one base image seen many ways, without a render each.

A variation is a projective warp (crop, scale, rotation, perspective) followed by a
photometric change (contrast stretch, gamma, Gaussian blur, additive sensor-like noise).
Each is drawn from a ``numpy.random.Generator``, so the same seed gives the same
variation and the same pixels; :meth:`ImageVariation.as_row` gives its parameters for the
frames table.

Pixel convention is OpenCV's (pixel (0, 0) is the centre of the top-left pixel). Grey values
are 8-bit digital numbers (DN, 0-255). Angles are radians inside, degrees in the rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from deckmark.errors import DeckmarkError

# The noise field is drawn once per image size from this seed and cropped at a random offset
# per frame: drawing 300k normal deviates a frame cost as much as the quad search itself.
NOISE_SEED = 20221
# Ranges of the photometric draw (see ImageVariation.draw_photometric).
GAMMA_RANGE = (0.5, 2.0)           # output = input ** gamma on [0, 1]; log-uniform
BLUR_PROBABILITY = 0.6
BLUR_SIGMA_PX = (0.3, 1.6)         # Gaussian standard deviation, pixels
NOISE_PROBABILITY = 0.7
NOISE_SIGMA_DN = (0.5, 8.0)        # additive Gaussian, 8-bit grey levels
PERSPECTIVE_MAX = 0.12             # largest corner shift, fraction of the image side


@lru_cache(maxsize=4)
def _noise_field(height_px: int, width_px: int) -> np.ndarray:
    rng = np.random.default_rng([NOISE_SEED, height_px, width_px])
    return rng.standard_normal((2 * height_px, 2 * width_px), dtype=np.float32)


def rotation_scale(rotation_rad: float, scale: float) -> np.ndarray:
    """3x3 rotation by ``rotation_rad`` (counter-clockwise as viewed, y down) times ``scale``."""
    c, s = math.cos(rotation_rad), math.sin(rotation_rad)
    return np.array([[scale * c, -scale * s, 0.0], [scale * s, scale * c, 0.0], [0.0, 0.0, 1.0]])


def translation(dx: float, dy: float) -> np.ndarray:
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


def perspective_jitter(rng: np.random.Generator, width_px: int, height_px: int,
                       amount: float) -> np.ndarray:
    """3x3 homography moving each image corner by up to ``amount`` of the image side."""
    import cv2

    src = np.float32([[0, 0], [width_px, 0], [width_px, height_px], [0, height_px]])
    shift = rng.uniform(-amount, amount, (4, 2)) * np.array([width_px, height_px])
    return cv2.getPerspectiveTransform(src, (src + shift).astype(np.float32)).astype(float)


@dataclass(frozen=True)
class ImageVariation:
    """One draw of the warp and the photometric change.

    Attributes
    ----------
    homography : ndarray (3, 3)
        Output pixel <- source pixel (OpenCV's ``warpPerspective`` matrix, not inverted).
    out_width_px, out_height_px : int
        Size of the varied image.
    rotation_deg : float
        In-plane rotation of the warp, degrees.
    scale : float
        Output pixels per source pixel of the warp (before the perspective part).
    perspective : float
        Largest corner shift of the perspective part, fraction of the image side.
    stretch : bool
        Stretch the grey levels between the 1st and 99.5th percentiles first (an
        auto-exposure; renders of a dark sea come out dim).
    gamma : float
        ``out = in ** gamma`` on grey levels scaled to [0, 1].
    blur_sigma_px : float
        Gaussian blur, standard deviation in output pixels (0: none).
    noise_sigma_dn : float
        Additive Gaussian noise, standard deviation in 8-bit grey levels (0: none).
    noise_offset : tuple of int
        (row, column) where this frame's noise is cut from the shared noise field.
    """

    homography: np.ndarray
    out_width_px: int
    out_height_px: int
    rotation_deg: float = 0.0
    scale: float = 1.0
    perspective: float = 0.0
    stretch: bool = False
    gamma: float = 1.0
    blur_sigma_px: float = 0.0
    noise_sigma_dn: float = 0.0
    noise_offset: tuple[int, int] = field(default=(0, 0))

    @staticmethod
    def draw_warp(rng: np.random.Generator, src_width_px: int, src_height_px: int, out_width_px: int,
                  out_height_px: int, *, scale: float | None = None, crop_range: tuple[float, float] = (0.3, 1.0),
                  perspective_max: float = PERSPECTIVE_MAX) -> dict:
        """A random projective warp of a source image onto the output, as keyword fields.

        Parameters
        ----------
        scale : float, optional
            Output pixels per source pixel. None: a random crop of ``crop_range`` (fraction of
            the source's side) is scaled to fill the output, i.e. ``scale = fit / crop``.
        crop_range : (float, float)
            Side of the crop as a fraction of the source, when ``scale`` is None.
        perspective_max : float
            The perspective part moves each corner by up to a random fraction in
            ``[0, perspective_max]`` of the image side.

        The warp centres a random point of the source (away from its edges by half the
        crop) on the output centre, rotates it by a uniform angle and applies the perspective
        part about the output.
        """
        if scale is None:
            crop = rng.uniform(*crop_range)
            fit = max(out_width_px / src_width_px, out_height_px / src_height_px)
            scale = fit / crop
        else:
            crop = min(1.0, max(out_width_px, out_height_px) / (scale * max(src_width_px, src_height_px)))
        rot = rng.uniform(0.0, 2.0 * math.pi)
        # centre of the view on the source: inside the source by half the crop
        half = 0.5 * crop
        cx = src_width_px * rng.uniform(half, 1.0 - half) if half < 0.5 else src_width_px / 2.0
        cy = src_height_px * rng.uniform(half, 1.0 - half) if half < 0.5 else src_height_px / 2.0
        amount = rng.uniform(0.0, perspective_max)
        P = perspective_jitter(rng, out_width_px, out_height_px, amount)
        centre_out = translation(out_width_px / 2.0, out_height_px / 2.0)
        H = P @ centre_out @ rotation_scale(rot, scale) @ translation(-cx, -cy)
        return {"homography": H, "out_width_px": int(out_width_px), "out_height_px": int(out_height_px),
                "rotation_deg": math.degrees(rot), "scale": float(scale), "perspective": float(amount)}

    @staticmethod
    def draw_photometric(rng: np.random.Generator, out_width_px: int, out_height_px: int, *,
                         stretch: bool = False) -> dict:
        """Random gamma, blur and noise, as keyword fields (see the module constants for ranges)."""
        gamma = math.exp(rng.uniform(math.log(GAMMA_RANGE[0]), math.log(GAMMA_RANGE[1])))
        blur = float(rng.uniform(*BLUR_SIGMA_PX)) if rng.random() < BLUR_PROBABILITY else 0.0
        noise = float(rng.uniform(*NOISE_SIGMA_DN)) if rng.random() < NOISE_PROBABILITY else 0.0
        offset = (int(rng.integers(0, out_height_px + 1)), int(rng.integers(0, out_width_px + 1)))
        return {"stretch": bool(stretch), "gamma": float(gamma), "blur_sigma_px": blur, "noise_sigma_dn": noise,
                "noise_offset": offset}

    @classmethod
    def draw(cls, rng: np.random.Generator, src_width_px: int, src_height_px: int, out_width_px: int,
             out_height_px: int, *, scale: float | None = None, stretch: bool = False,
             crop_range: tuple[float, float] = (0.3, 1.0), perspective_max: float = PERSPECTIVE_MAX
             ) -> "ImageVariation":
        """A full random variation (warp, then photometric), deterministic in ``rng``'s state."""
        for name, v in (("out_width_px", out_width_px), ("out_height_px", out_height_px),
                        ("src_width_px", src_width_px), ("src_height_px", src_height_px)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 8:
                raise DeckmarkError(f"expected a whole number of at least 8 pixels, got {v!r}",
                                    source="image variation", field=name)
        warp = cls.draw_warp(rng, src_width_px, src_height_px, out_width_px, out_height_px, scale=scale,
                             crop_range=crop_range, perspective_max=perspective_max)
        photo = cls.draw_photometric(rng, out_width_px, out_height_px, stretch=stretch)
        return cls(**warp, **photo)

    @classmethod
    def identity(cls, width_px: int, height_px: int) -> "ImageVariation":
        """The variation that leaves an image as it is."""
        return cls(np.eye(3), int(width_px), int(height_px))

    def warp(self, src: np.ndarray) -> np.ndarray:
        """The geometric part only (bilinear, edges mirrored so that no artificial border edge appears)."""
        import cv2

        if np.allclose(self.homography, np.eye(3)) and src.shape == (self.out_height_px, self.out_width_px):
            return src
        return cv2.warpPerspective(src, self.homography, (self.out_width_px, self.out_height_px),
                                   flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)

    def photometric(self, img: np.ndarray) -> np.ndarray:
        """The photometric part only, on an 8-bit image of the output size."""
        import cv2

        out = img
        if self.stretch:
            lo, hi = np.percentile(out, (1.0, 99.5))
            if hi - lo >= 1.0:
                lut = np.clip((np.arange(256) - lo) * (255.0 / (hi - lo)), 0, 255).round().astype(np.uint8)
                out = cv2.LUT(out, lut)
        if self.gamma != 1.0:
            lut = (255.0 * (np.arange(256) / 255.0) ** self.gamma).round().astype(np.uint8)
            out = cv2.LUT(out, lut)
        if self.blur_sigma_px > 0.0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma_px)
        if self.noise_sigma_dn > 0.0:
            h, w = out.shape
            r, c = self.noise_offset
            noise = _noise_field(h, w)[r:r + h, c:c + w]
            out = np.clip(out.astype(np.float32) + self.noise_sigma_dn * noise, 0.0, 255.0)
            out = (out + 0.5).astype(np.uint8)
        return np.ascontiguousarray(out)

    def apply(self, src: np.ndarray) -> np.ndarray:
        """The varied image: :meth:`warp`, then :meth:`photometric` (uint8, C-contiguous)."""
        if not isinstance(src, np.ndarray) or src.ndim != 2 or src.dtype != np.uint8:
            raise DeckmarkError(f"expected an 8-bit grayscale image, got "
                                f"{getattr(src, 'dtype', type(src).__name__)} of shape {getattr(src, 'shape', '?')}",
                                source="image variation", field="image")
        return self.photometric(self.warp(src))

    def as_row(self) -> dict:
        """The parameters, one column each, with units in the names."""
        return {"rotation_deg": float(self.rotation_deg), "scale": float(self.scale),
                "perspective": float(self.perspective), "gamma": float(self.gamma),
                "blur_sigma_px": float(self.blur_sigma_px), "noise_sigma_dn": float(self.noise_sigma_dn)}
