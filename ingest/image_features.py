"""Classical appearance descriptors of rendered views, stored as DeepFeature nodes (issue 14).

No model to download and nothing to train: a view's descriptor is its object pixels' colour
(a hue x saturation histogram and a value histogram, in HSV) next to its shape (a histogram of
gradient orientations over a 4 x 4 grid of the silhouette's bounding box, HOG-like, plus the
silhouette's aspect and fill). Each part is L2-normalised, so the cosine similarity of two
descriptors weighs colour and shape alike. Views of one model land closer to each other than to
other models' views (tests/test_multimodal_features.py), which is what a merge that looks at
media needs from them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DESCRIPTOR", "DIMS", "cosine", "describe", "nearest"]

HUE_BINS, SAT_BINS, VAL_BINS = 12, 3, 4
GRID, ORIENTATIONS, CROP = 4, 8, 32
DESCRIPTOR = (f"hsv {HUE_BINS}x{SAT_BINS}+{VAL_BINS} | grad-orient {GRID}x{GRID}x{ORIENTATIONS}"
              " | silhouette 2")
DIMS = HUE_BINS * SAT_BINS + VAL_BINS + GRID * GRID * ORIENTATIONS + 2


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def describe(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The descriptor (float32, DIMS) of an RGB image (H x W x 3, uint8) and its object mask
    (H x W bool); a mask with no pixels gives the zero vector."""
    from PIL import Image

    if rgb.ndim != 3 or rgb.shape[2] != 3 or mask.shape != rgb.shape[:2]:
        raise ValueError(f"describe needs an H x W x 3 image and an H x W mask, got "
                         f"{rgb.shape} and {mask.shape}")
    if not mask.any():
        return np.zeros(DIMS, np.float32)
    hsv = np.asarray(Image.fromarray(rgb, "RGB").convert("HSV"), dtype=np.int32)[mask]
    hs = (hsv[:, 0] * HUE_BINS // 256) * SAT_BINS + hsv[:, 1] * SAT_BINS // 256
    colour = np.concatenate([np.bincount(hs, minlength=HUE_BINS * SAT_BINS),
                             np.bincount(hsv[:, 2] * VAL_BINS // 256, minlength=VAL_BINS)])
    rows, cols = np.nonzero(mask)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    grey = np.asarray(Image.fromarray(rgb[r0:r1, c0:c1], "RGB").convert("L")
                      .resize((CROP, CROP), Image.Resampling.BILINEAR), np.float64)
    sil = np.asarray(Image.fromarray(mask[r0:r1, c0:c1].astype(np.uint8) * 255)
                     .resize((CROP, CROP), Image.Resampling.BILINEAR), np.float64) / 255
    gy, gx = np.gradient(grey * 0.5 + sil * 127.5)  # texture and outline together
    mag = np.hypot(gx, gy)
    ori = ((np.arctan2(gy, gx) % np.pi) / np.pi * ORIENTATIONS).astype(int) % ORIENTATIONS
    cell = (np.arange(CROP) * GRID // CROP)
    idx = (cell[:, None] * GRID + cell[None, :]) * ORIENTATIONS + ori
    shape = np.bincount(idx.ravel(), weights=mag.ravel(), minlength=GRID * GRID * ORIENTATIONS)
    h, w = r1 - r0, c1 - c0
    silhouette = np.array([min(h, w) / max(h, w), len(rows) / (h * w)])
    out = np.concatenate([_unit(colour.astype(np.float64)), _unit(shape), _unit(silhouette)])
    return (out / np.sqrt(3)).astype(np.float32)


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    """Cosine similarity in [-1, 1] (0 when either vector is zero)."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return float(np.dot(a, b) / (na * nb)) if na > 0 and nb > 0 else 0.0


def nearest(query: np.ndarray, candidates: dict[str, np.ndarray], k: int = 5
            ) -> list[tuple[str, float]]:
    """The ``k`` candidates most similar to ``query`` (name, cosine), best first, ties by name."""
    scored = sorted(((name, cosine(query, v)) for name, v in candidates.items()),
                    key=lambda t: (-t[1], t[0]))
    return scored[:max(0, k)]
