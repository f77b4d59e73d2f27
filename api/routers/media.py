"""Media upload (multipart, bounded by media_max_bytes) and download by content key.

Media are contributors' bytes served from the API's own origin, so a download must never run
as a page of the app: every answer carries ``X-Content-Type-Options: nosniff`` and a CSP that
sandboxes it (no script, no same-origin access), and a type outside
``settings.media_inline_types`` (HTML, SVG, XML, scripts, anything unknown) is sent as an
attachment.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path as Path_
from typing import Annotated

from fastapi import APIRouter, File, Form, Path, Query, UploadFile
from fastapi.responses import Response, StreamingResponse
from pydantic import BaseModel, Field

from api.deps import Contributor, Reader, ServiceDep
from api.errors import error_responses
from api.schemas import MediaOut
from engine.media import CHUNK_BYTES

router = APIRouter(tags=["media"])

KEY = Annotated[str, Path(description="sha256 of the content, 64 lowercase hex digits",
                          examples=["9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08"])]


@router.post("/media", status_code=201, response_model=MediaOut,
             summary="Upload a media object (image, point cloud, weights); returns its key",
             description="Multipart form with a `file` part; optional `mime` overrides the "
             "detected type. The key is the sha256 of the content, so the same bytes uploaded "
             "twice are stored once. Larger than media_max_bytes: 413, nothing stored.",
             responses=error_responses(400, 401, 403, 413, 422, 502))
def upload(service: ServiceDep, _: Contributor,
           file: Annotated[UploadFile, File(description="the content")],
           mime: Annotated[str | None, Form(description="MIME type, e.g. image/png")] = None
           ) -> MediaOut:
    obj = service.media.put(file.file, filename=file.filename or None,
                            mime=mime or file.content_type or None)
    return MediaOut(key=obj.key, size=obj.size, mime=obj.mime, url=f"/media/{obj.key}")


@router.get("/media/{key}", summary="The content of a media object",
            response_class=StreamingResponse,
            responses=error_responses(400, 401, 404, 502)
            | {200: {"content": {"application/octet-stream": {}, "image/*": {}},
                     "description": "the bytes, with their MIME type"}})
def download(service: ServiceDep, _: Reader, key: KEY) -> StreamingResponse:
    media = service.media
    obj = media.stat(key)
    stream = media.open(key)

    def chunks() -> Iterator[bytes]:
        with stream as f:
            while chunk := f.read(CHUNK_BYTES):
                yield chunk

    return StreamingResponse(chunks(), media_type=obj.mime, headers={
        "Content-Length": str(obj.size), "ETag": f'"{obj.key}"',
        "Cache-Control": "public, max-age=31536000, immutable",
        **media_safety_headers(obj.key, obj.mime, service.settings.media_inline_types)})


@router.get("/media/{key}/thumbnail", summary="A small PNG of an image media object",
            response_class=Response,
            description="The longest side is `size` pixels (aspect kept). Made once per key and "
            "size, then served from data_dir/thumbnails (media never change: the key is their "
            "sha256). Media that are not images: 415; bytes that do not decode: 422.",
            responses=error_responses(400, 401, 404, 415, 422, 502)
            | {200: {"content": {"image/png": {}}, "description": "the thumbnail PNG"}})
def thumbnail(service: ServiceDep, _: Reader, key: KEY,
              size: Annotated[int, Query(ge=16, le=512, description="longest side, pixels")] = 128
              ) -> Response:
    from api.thumbnails import thumbnail as make

    png = make(service.media, key, size, Path_(service.settings.data_dir) / "thumbnails")
    return Response(png, media_type="image/png", headers={
        "ETag": f'"{key}-{size}"', "Cache-Control": "public, max-age=31536000, immutable",
        **media_safety_headers(key, "image/png", service.settings.media_inline_types)})


class MediaLink(BaseModel):
    """Where a client gets a medium's bytes: through the API, and straight from the store."""

    key: str
    size: int
    mime: str
    url: str = Field(description="the API's download path, GET /media/{key}")
    thumbnail_url: str | None = Field(description="GET /media/{key}/thumbnail, images only")
    direct_url: str | None = Field(description="a presigned GET URL of the object store "
                                   "(S3; lifetime s3_presign_expires_s), null on the file store")


@router.get("/media/{key}/link", response_model=MediaLink,
            summary="A medium's MIME type, size and URLs (presigned on S3)",
            description="What a client needs after an RQL answer named a medium by key: "
            "the API path, a thumbnail path for images and, on S3, a presigned URL that "
            "reads the object without going through the API.",
            responses=error_responses(400, 401, 404, 502))
def link(service: ServiceDep, _: Reader, key: KEY) -> MediaLink:
    from api.media_links import link_of  # the same links RQL answers carry

    return MediaLink(**link_of(service.media, key))


MEDIA_CSP = "default-src 'none'; img-src 'self' data:; style-src 'unsafe-inline'; sandbox"


def media_safety_headers(key: str, mime: str, inline_types: list[str]) -> dict[str, str]:
    """Headers that keep a media object from acting as a page of the app's origin."""
    inline = mime.split(";", 1)[0].strip().lower() in {t.lower() for t in inline_types}
    disposition = "inline" if inline else f'attachment; filename="{key}"'
    return {"X-Content-Type-Options": "nosniff", "Content-Security-Policy": MEDIA_CSP,
            "Content-Disposition": disposition}
