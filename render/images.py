"""A user's own images (``deck.texture``, ``marker.image``): read, checked, made reflectances.

A PNG (8 or 16 bit, grey or colour) is sRGB-encoded: its values are decoded to linear and
colour is reduced to Rec. 709 luminance; an EXR holds linear values (a ``Y`` channel, or ``R``,
``G``, ``B``). A deck texture's values are reflectances (0..1); a marker image's are the print's
inks: 0 gives ``black_reflectance``, 1 ``white_reflectance``. Each error names the scene file and
the field (``deck.texture.file``, ``marker.image.size_m``).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.store import file_digest

SIZE_TOLERANCE = 0.01           # a size or aspect ratio within 1 % of what is expected
IMAGE_SUFFIXES = (".png", ".exr")


def _srgb_to_linear(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def resolve_image(name: str, source: str | None) -> Path:
    p = Path(name)
    if not p.is_absolute() and source and not p.is_file():
        p = Path(source).parent / name
    return p


@lru_cache(maxsize=8)
def _read(path: str, sha256: str) -> np.ndarray:
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        import cv2

        img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError("it is not a readable PNG")
        scale = 65535.0 if img.dtype == np.uint16 else 255.0
        v = _srgb_to_linear(img.astype(np.float64) / scale)
        if v.ndim == 3 and v.shape[2] >= 3:
            v = v[:, :, :3] @ np.array([0.0722, 0.7152, 0.2126])   # OpenCV's BGR order
        elif v.ndim == 3:
            v = v[:, :, 0]                                          # grey with alpha
        return v.astype(np.float32)
    import OpenEXR

    try:
        with OpenEXR.File(path) as f:
            ch = {k: np.asarray(c.pixels, np.float64) for k, c in f.channels().items()}
    except Exception as exc:   # OpenEXR raises its own and Python errors for files it cannot read
        raise ValueError(f"it is not a readable EXR ({exc.__class__.__name__})") from None
    if "Y" in ch:
        v = ch["Y"]
    elif "RGB" in ch or "RGBA" in ch:
        v = (ch.get("RGB", ch.get("RGBA")))[:, :, :3] @ np.array([0.2126, 0.7152, 0.0722])
    elif {"R", "G", "B"} <= set(ch):
        v = 0.2126 * ch["R"] + 0.7152 * ch["G"] + 0.0722 * ch["B"]
    else:
        raise ValueError(f"it has no Y or R, G, B channels (it has {sorted(ch)})")
    return v.astype(np.float32)


def read_image(name: str, size_m: tuple[float, float], *, source: str | None, field: str) -> np.ndarray:
    """A user's image as linear values (H, W) float32, checked against its physical size.

    Raises
    ------
    DeckmarkError
        Naming the scene file and ``field`` (``deck.texture`` or ``marker.image``): a missing
        file, a format other than PNG or EXR, an unreadable file, values outside 0..1, or an
        aspect ratio that is not that of ``size_m`` (within 1 %).
    """
    src = source or "scene"
    p = resolve_image(name, source)
    if p.suffix.lower() not in IMAGE_SUFFIXES:
        raise DeckmarkError(f"{name!r}: expected a PNG or EXR image (.png, .exr), got {p.suffix or 'no suffix'!r}",
                            source=src, field=f"{field}.file")
    if not p.is_file():
        raise DeckmarkError(f"no such image file {str(p)!r}", source=src, field=f"{field}.file")
    try:
        v = _read(str(p.resolve()), file_digest(p)["sha256"])   # keyed by content: an edited file is read again
    except ValueError as exc:
        raise DeckmarkError(f"{str(p)!r}: {exc}", source=src, field=f"{field}.file") from None
    if not np.all(np.isfinite(v)) or v.min() < 0.0 or v.max() > 1.0:
        raise DeckmarkError(f"{str(p)!r}: expected values in 0..1 (reflectances), got {v.min():.3g}..{v.max():.3g}",
                            source=src, field=f"{field}.file")
    h, w = v.shape
    if abs((w / h) / (size_m[0] / size_m[1]) - 1.0) > SIZE_TOLERANCE:
        raise DeckmarkError(f"{str(p)!r} is {w} x {h} px, aspect {w / h:.3f}, but size_m {list(size_m)} m has aspect "
                            f"{size_m[0] / size_m[1]:.3f}; expected the image's aspect ratio within 1 % of its size's",
                            source=src, field=f"{field}.size_m")
    return v


def check_images(spec, array) -> None:
    """The deck texture and marker image a scene names: readable, the right format and size."""
    d, m = spec.deck, spec.marker
    if d.texture is not None:
        read_image(d.texture.file, d.texture.size_m, source=spec.source, field="deck.texture")
        if min(d.texture.size_m) < 0.01:   # under 1 cm it would not cover a texel of the deck's map (4 mm)
            raise DeckmarkError(f"a {list(d.texture.size_m)} m texture is too small to draw; expected at least 1 cm "
                                f"on each side", source=spec.source or "scene", field="deck.texture.size_m")
        Lx, Ly = d.size_m
        if d.texture.size_m[0] > Lx + 1e-9 or d.texture.size_m[1] > Ly + 1e-9:
            raise DeckmarkError(f"a {list(d.texture.size_m)} m texture does not fit on the {Lx} x {Ly} m deck",
                                source=spec.source or "scene", field="deck.texture.size_m")
    if m is not None and m.image is not None and array is not None:
        read_image(m.image.file, m.image.size_m, source=spec.source, field="marker.image")
        want = (array.width_m, array.height_m)
        if any(abs(g / w_ - 1.0) > SIZE_TOLERANCE for g, w_ in zip(m.image.size_m, want)):
            raise DeckmarkError(f"size_m {list(m.image.size_m)} m is not the array's {want[0]:.4f} x {want[1]:.4f} m; "
                                f"expected the print of {array.name} at its size (within 1 %)",
                                source=spec.source or "scene", field="marker.image.size_m")


def marker_image(spec, array, texel_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The user's print as reflectances and its 3x3 pixel -> array-metres matrix (row 0 = the print's top).

    ``texel_m``: the frame's prefilter texel on the print (m, ``deck.marker_texel_m``). An image
    whose pixels are finer than that is area-averaged to about it (each new pixel the mean of
    those it covers), as the deck's map is (``deck.py``): nearest-texel lookups of a much finer
    image make each sample of a frame's pixel read another of its pixels.
    """
    m = spec.marker
    v = read_image(m.image.file, m.image.size_m, source=spec.source, field="marker.image")
    h, w = v.shape
    k = round(texel_m / (array.width_m / w)) if texel_m else 1
    if k >= 2:
        import cv2

        v = cv2.resize(v, (max(2, round(w / k)), max(2, round(h / k))), interpolation=cv2.INTER_AREA)
        h, w = v.shape
    refl = (m.black_reflectance + (m.white_reflectance - m.black_reflectance) * v).astype(np.float32)
    sx, sy = array.width_m / w, array.height_m / h
    A = np.array([[sx, 0.0, -array.width_m / 2 + 0.5 * sx], [0.0, sy, -array.height_m / 2 + 0.5 * sy], [0, 0, 1.0]])
    return refl, A


def image_digests(spec) -> dict:
    """SHA-256 of each user image a scene names, by field: a changed image makes a new frame id."""
    out = {}
    if spec.deck.texture is not None:
        out["deck.texture"] = file_digest(resolve_image(spec.deck.texture.file, spec.source))["sha256"]
    if spec.marker is not None and spec.marker.image is not None:
        out["marker.image"] = file_digest(resolve_image(spec.marker.image.file, spec.source))["sha256"]
    return out
