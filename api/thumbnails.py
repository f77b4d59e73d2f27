"""Small PNG thumbnails of image media, cached on disk by content key.

A node panel shows a dozen renders at once; sending each full image (or a camera's JPEG) would
cost the page more than the graph does. Media are immutable (the key is the sha256 of the
bytes), so a thumbnail made once is right forever: it is written to
``data_dir/thumbnails/<key>-<size>.png`` (atomically) and served from there afterwards.
"""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

from api.errors import APIError, InvalidInput
from engine.media import MediaStore

__all__ = ["IMAGE_TYPES", "MAX_PIXELS", "THUMB_SIZES", "thumbnail"]

IMAGE_TYPES = ("image/png", "image/jpeg", "image/gif", "image/webp", "image/bmp")
THUMB_SIZES = (16, 512)
# Decoding a 20000 x 20000 PNG takes 1.6 GB: images over this many pixels are refused.
MAX_PIXELS = 40_000_000


def thumbnail(media: MediaStore, key: str, size: int, cache_dir: Path) -> bytes:
    """The PNG thumbnail (longest side ``size``, aspect kept) of the image ``key``.

    Raises the media store's not-found error for an unknown key, 415 for media that are not
    images and 422 for bytes that do not decode (nothing is cached then)."""
    lo, hi = THUMB_SIZES
    if not lo <= size <= hi:
        raise InvalidInput(f"thumbnail size {size} is out of range: give {lo}..{hi} pixels",
                           details={"size": size})
    obj = media.stat(key)
    mime = obj.mime.split(";", 1)[0].strip().lower()
    if mime not in IMAGE_TYPES:
        raise APIError(f"media {key} is {obj.mime}, not an image: thumbnails are made of "
                       f"{', '.join(IMAGE_TYPES)} only (GET /media/{key} gives the bytes)",
                       status=415, type="unsupported_media_type", details={"mime": obj.mime})
    cached = cache_dir / f"{obj.key}-{size}.png"
    if cached.is_file():
        return cached.read_bytes()
    with media.open(key) as f:
        data = f.read()
    png = _render(data, key, size)
    cache_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=cache_dir, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(png)
        os.replace(tmp, cached)
    except OSError:
        Path(tmp).unlink(missing_ok=True)  # a cache that cannot be written only costs time
    return png


def _render(data: bytes, key: str, size: int) -> bytes:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as img:
            if img.width * img.height > MAX_PIXELS:
                raise InvalidInput(f"media {key} is {img.width}x{img.height} pixels, over the "
                                   f"{MAX_PIXELS:,} a thumbnail is made from",
                                   details={"width": img.width, "height": img.height})
            img.draft("RGB", (size, size))  # JPEG: decode at a reduced scale
            img.seek(0)  # an animation: its first frame
            thumb = img.convert("RGBA" if "A" in img.getbands() or "transparency" in img.info
                                else "RGB")
            thumb.thumbnail((size, size), Image.Resampling.LANCZOS)
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError) as exc:
        raise InvalidInput(f"media {key} does not decode as an image ({exc}); no thumbnail",
                           details={"key": key}) from None
    buf = io.BytesIO()
    thumb.save(buf, format="PNG")
    return buf.getvalue()
