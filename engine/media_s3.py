"""S3 backend of the media store (AWS S3, MinIO or any S3-compatible server, through boto3).

Objects live at ``s3://bucket/prefix/<sha256>`` with their MIME type as ``Content-Type``. An
upload is spooled to a local temp file while it is hashed (the key is the hash, so it must be
known before the object is named), then sent with boto3's managed transfer, which switches to a
multipart upload above its threshold and streams the file part by part.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, BinaryIO

import boto3
from boto3.exceptions import S3UploadFailedError
from boto3.s3.transfer import TransferConfig
from botocore.config import Config
from botocore.exceptions import (
    BotoCoreError,
    ClientError,
    EndpointConnectionError,
    NoCredentialsError,
)

from engine.media import (
    CHUNK_BYTES,
    MediaBackendError,
    MediaNotFound,
    MediaObject,
    check_key,
    detect_mime,
    spool,
)

if TYPE_CHECKING:
    from engine.settings import Settings

__all__ = ["S3MediaStore", "make_s3_client"]

_MISSING = {"404", "NoSuchKey", "NotFound"}
_DENIED = {"403", "AccessDenied", "InvalidAccessKeyId", "SignatureDoesNotMatch"}


def make_s3_client(
    *,
    endpoint_url: str | None = None,
    access_key_id: str | None = None,
    secret_access_key: str | None = None,
    region: str = "us-east-1",
) -> Any:
    """A boto3 S3 client; path-style addressing for custom endpoints (MinIO, moto, Ceph).

    Credentials left as None fall back to boto3's own chain (instance role, ~/.aws).
    """
    config = Config(
        signature_version="s3v4",
        s3={"addressing_style": "path"} if endpoint_url else {},
        retries={"max_attempts": 3, "mode": "standard"},
        connect_timeout=5,
        read_timeout=60,
    )
    session = boto3.session.Session(
        aws_access_key_id=access_key_id,
        aws_secret_access_key=secret_access_key,
        region_name=region,
    )
    return session.client("s3", endpoint_url=endpoint_url, config=config)


class S3MediaStore:
    """Content-addressed blobs in one bucket under an optional key prefix."""

    def __init__(
        self,
        client: Any,
        bucket: str,
        prefix: str = "",
        *,
        max_bytes: int,
        chunk_bytes: int = CHUNK_BYTES,
        presign_expires_s: int = 3600,
        transfer_config: TransferConfig | None = None,
        presign_client: Any | None = None,
    ) -> None:
        self.client = client
        self.presign_client = presign_client or client  # its endpoint goes into URLs
        self.bucket = bucket
        self.prefix = prefix.strip("/")
        self.max_bytes = max_bytes
        self.chunk_bytes = chunk_bytes
        self.presign_expires_s = presign_expires_s
        self.transfer_config = transfer_config or TransferConfig()

    @classmethod
    def from_settings(
        cls, settings: Settings, bucket: str, prefix: str = "", **kwargs: Any
    ) -> S3MediaStore:
        """The store for ``s3://bucket/prefix`` with endpoint, credentials and limits from
        the settings.

        Presigned URLs are signed for ``s3_public_endpoint_url`` when it is set: in a compose
        network the server talks to ``http://minio:9000``, which robots outside cannot
        resolve, and the host is part of the signature, so it cannot be rewritten later.
        """
        access = {
            "access_key_id": settings.s3_access_key_id,
            "secret_access_key": settings.s3_secret_access_key,
            "region": settings.s3_region,
        }
        client = make_s3_client(endpoint_url=settings.s3_endpoint_url, **access)
        public = settings.s3_public_endpoint_url
        if public and public != settings.s3_endpoint_url:
            kwargs.setdefault("presign_client", make_s3_client(endpoint_url=public, **access))
        kwargs.setdefault("max_bytes", settings.media_max_bytes)
        kwargs.setdefault("presign_expires_s", settings.s3_presign_expires_s)
        return cls(client, bucket, prefix, **kwargs)

    def __repr__(self) -> str:
        where = f"s3://{self.bucket}/{self.prefix}".rstrip("/")
        return f"S3MediaStore({where!r}, endpoint={self.client.meta.endpoint_url!r})"

    def object_key(self, key: str) -> str:
        """The S3 object name of a media key."""
        key = check_key(key)
        return f"{self.prefix}/{key}" if self.prefix else key

    @contextmanager
    def _errors(self, what: str, key: str | None = None) -> Iterator[None]:
        """Turn boto errors into media errors that say what to fix."""
        endpoint = self.client.meta.endpoint_url
        try:
            yield
        except ClientError as exc:
            err = exc.response.get("Error", {})
            code = str(err.get("Code", ""))
            if key is not None and code in _MISSING:
                raise MediaNotFound(key) from None
            raise self._backend_error(what, code, err.get("Message") or str(exc)) from exc
        except S3UploadFailedError as exc:  # upload_file wraps the ClientError in text
            text = str(exc)
            code = next((c for c in ("NoSuchBucket", *_DENIED) if c in text), "")
            raise self._backend_error(what, code, text) from exc
        except NoCredentialsError as exc:
            raise MediaBackendError(
                f"S3 {what} failed: no credentials; set ROBOBRAIN_S3_ACCESS_KEY_ID and "
                f"ROBOBRAIN_S3_SECRET_ACCESS_KEY (or give the machine an IAM role)"
            ) from exc
        except EndpointConnectionError as exc:
            raise MediaBackendError(
                f"S3 {what} failed: cannot reach the S3 endpoint {endpoint}; check "
                f"ROBOBRAIN_S3_ENDPOINT_URL and that the server is up"
            ) from exc
        except BotoCoreError as exc:
            raise MediaBackendError(f"S3 {what} failed at {endpoint}: {exc}") from exc

    def _backend_error(self, what: str, code: str, message: str) -> MediaBackendError:
        endpoint = self.client.meta.endpoint_url
        if code == "NoSuchBucket":
            return MediaBackendError(
                f"S3 {what} failed: bucket {self.bucket!r} does not exist at {endpoint}; "
                f"create it (docker-compose's minio-init service does) or fix ROBOBRAIN_MEDIA"
            )
        if code in _DENIED:
            return MediaBackendError(
                f"S3 {what} failed: access denied to bucket {self.bucket!r} at {endpoint} "
                f"({code}); check ROBOBRAIN_S3_ACCESS_KEY_ID / ROBOBRAIN_S3_SECRET_ACCESS_KEY"
            )
        return MediaBackendError(f"S3 {what} failed at {endpoint}: {code} {message}".strip())

    def _head(self, key: str) -> MediaObject | None:
        okey = self.object_key(key)
        try:
            with self._errors("stat", key):
                head = self.client.head_object(Bucket=self.bucket, Key=okey)
        except MediaNotFound:
            return None
        return MediaObject(key, int(head["ContentLength"]), head.get("ContentType") or "")

    def put(
        self, stream: BinaryIO | bytes, filename: str | None = None, mime: str | None = None
    ) -> MediaObject:
        """Store a blob; see ``MediaStore.put``. Bytes already stored are not sent again."""
        declared = detect_mime(b"", None, mime) if mime else None  # validate before reading
        with spool(
            stream, max_bytes=self.max_bytes, chunk_bytes=self.chunk_bytes, filename=filename
        ) as up:
            existing = self._head(up.key)
            if existing is not None:
                return existing
            obj = MediaObject(up.key, up.size, detect_mime(up.head, filename, declared))
            with self._errors("upload"):
                self.client.upload_file(
                    str(up.path),
                    self.bucket,
                    self.object_key(up.key),
                    ExtraArgs={"ContentType": obj.mime, "Metadata": {"sha256": up.key}},
                    Config=self.transfer_config,
                )
            return obj

    def open(self, key: str) -> BinaryIO:
        """A streaming body of the object (read it in chunks; close it when done)."""
        okey = self.object_key(key)
        with self._errors("download", key):
            return self.client.get_object(Bucket=self.bucket, Key=okey)["Body"]

    def exists(self, key: str) -> bool:
        """Whether the object is stored (one HEAD request)."""
        return self._head(key) is not None

    def stat(self, key: str) -> MediaObject:
        """Size and MIME type of a stored object."""
        obj = self._head(key)
        if obj is None:
            raise MediaNotFound(key)
        return obj

    def url(self, key: str) -> str | None:
        """A presigned GET URL, valid for ``presign_expires_s`` seconds."""
        return self.link(key)[1]

    def link(self, key: str) -> tuple[MediaObject, str | None]:
        """The object's size and type (one HEAD, which also proves it exists) and a
        presigned GET URL (signed locally: no second request)."""
        obj = self.stat(key)
        okey = self.object_key(key)
        with self._errors("presign", key):  # signing is local: no request is made
            url = self.presign_client.generate_presigned_url(
                "get_object",
                Params={"Bucket": self.bucket, "Key": okey},
                ExpiresIn=self.presign_expires_s,
            )
        return obj, url
