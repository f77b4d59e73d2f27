"""Support for the browser tests: a seeded data dir, the real API server on a loopback port,
Debian's chromium under Playwright, and a PNG reader to check what the page drew.

Chromium is the system one (``/usr/bin/chromium``, installed by ``make setup``); Playwright
never downloads a browser here. WebGL runs in software (SwiftShader).
"""

from __future__ import annotations

import io
import os
import shutil
import socket
import struct
import subprocess
import sys
import time
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

CHROMIUM = os.environ.get("ROBOBRAIN_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader", "--disable-dev-shm-usage", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
    "--disable-default-apps", "--mute-audio", "--hide-scrollbars",
]
ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "bench" / "out"  # gitignored


def browser_missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    try:
        import playwright  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install -e '.[dev]')"
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        return f"{CHROMIUM} is missing (make setup installs Debian's chromium)"
    if not (ROOT / "api" / "static" / "vendor" / "robobrain-ui.js").exists():
        return "the visualizer bundle is not built (make setup runs npm ci and the build)"
    return None


# -- a small graph with a 'mug' ------------------------------------------------------------
def png(width: int, height: int, rgb: tuple[int, int, int]) -> bytes:
    """A solid-color PNG with a darker border (a thumbnail to show in the node panel)."""
    rows = []
    for y in range(height):
        row = bytearray([0])
        for x in range(width):
            edge = x < 3 or y < 3 or x >= width - 3 or y >= height - 3
            row += bytes(c // 2 for c in rgb) if edge else bytes(rgb)
        rows.append(bytes(row))
    raw = zlib.compress(b"".join(rows))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2,
                                                            0, 0, 0))
            + chunk(b"IDAT", raw) + chunk(b"IEND", b""))


MUG_EDGES = [
    ("mug", "IsTypeOf", "cup"), ("mug", "HasMaterial", "ceramic"),
    ("mug", "HasAttribute", "graspable"), ("mug", "HasAttribute", "fragile"),
    ("mug", "HasAffordance", "pouring"), ("mug", "HasAffordance", "drinking"),
    ("mug", "HasPart", "mug_handle"), ("mug", "HasLocation", "kitchen"),
    ("mug", "SimilarTo", "glass"), ("human", "CanUse", "mug"),
    ("cup", "IsTypeOf", "container"), ("glass", "IsTypeOf", "container"),
    ("glass", "HasAttribute", "fragile"), ("human", "CanUse", "glass"),
]
KITCHEN_ITEMS = 40  # more than one page of the explorer's fan-out: "show more" has work


def seed_feeds(media_key: str | None) -> list[dict[str, Any]]:
    """Two sources (so provenance lists two feeds for 'mug')."""
    kinds = {"mug": "Object", "cup": "Object", "glass": "Object", "container": "Concept",
             "ceramic": "Attribute", "graspable": "Attribute", "fragile": "Attribute",
             "pouring": "Affordance", "drinking": "Affordance", "mug_handle": "Object",
             "kitchen": "Concept", "human": "Human"}
    nodes = []
    for handle, kind in kinds.items():
        spec: dict[str, Any] = {"handle": handle, "name": handle.replace("_", " "),
                                "type": kind}
        if handle == "mug":
            spec["props"] = {"capacity_ml": 350, "color": "white"}
            if media_key:
                spec["media"] = [{"key": media_key, "mime": "image/png"}]
        nodes.append(spec)
    items = [f"utensil_{i:02d}" for i in range(KITCHEN_ITEMS)]
    nodes += [{"handle": h, "name": h.replace("_", " "), "type": "Object"} for h in items]
    edges = [{"src": s, "type": t, "dst": d} for s, t, d in MUG_EDGES]
    edges += [{"src": h, "type": "HasLocation", "dst": "kitchen"} for h in items]
    first = {"source": "household-objects", "source_version": "1", "nodes": nodes,
             "edges": edges, "source_url": "http://example.org/household"}
    second = {"source": "affordance-lab", "source_version": "2",
              "nodes": [{"handle": "mug"}, {"handle": "drinking"}, {"handle": "human"}],
              "edges": [{"src": "mug", "type": "HasAffordance", "dst": "drinking"},
                        {"src": "human", "type": "CanUse", "dst": "mug"}]}
    return [first, second]


def seed_data_dir(data_dir: Path) -> dict[str, Any]:
    """Write the seed graph (and a thumbnail for 'mug') into ``data_dir`` through the KB."""
    from engine.media import open_media
    from engine.runtime import Engine
    from engine.settings import Settings
    from ingest.parser import submit_feeds

    settings = Settings(data_dir=data_dir, starter_knowledge="none")
    media = open_media(settings)
    obj = media.put(io.BytesIO(png(64, 64, (70, 130, 180))), filename="mug.png",
                    mime="image/png")
    engine = Engine(settings)
    try:
        submit_feeds(engine.kb, seed_feeds(obj.key))
        report = engine.drain()
        assert report.rejected == 0, report
        return {"media_key": obj.key, "nodes": engine.store.count_nodes(),
                "edges": engine.store.count_edges()}
    finally:
        engine.close()


# -- the real server ----------------------------------------------------------------------
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def run_server(data_dir: Path, *, env: dict[str, str] | None = None,
               timeout: float = 60.0) -> Iterator[str]:
    """uvicorn serving ``api.app:app_from_env`` on a free loopback port until the block ends."""
    port = free_port()
    full_env = {**os.environ, "ROBOBRAIN_DATA_DIR": str(data_dir),
                "ROBOBRAIN_STARTER_KNOWLEDGE": "none", "ROBOBRAIN_HOST": "127.0.0.1",
                "ROBOBRAIN_PORT": str(port), **(env or {})}
    log = open(data_dir.parent / f"server-{port}.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "--factory", "api.app:app_from_env",
         "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"],
        cwd=ROOT, env=full_env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"the server exited with {proc.returncode}: "
                                   + (data_dir.parent / f"server-{port}.log").read_text()[-2000:])
            try:
                if httpx.get(f"{base}/readyz", timeout=2.0).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise TimeoutError(f"the server on {base} was not ready in {timeout}s")
            time.sleep(0.1)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


# -- reading screenshots ------------------------------------------------------------------
def decode_png(data: bytes) -> tuple[int, int, int, bytes]:
    """(width, height, channels, pixels) of an 8-bit, non-interlaced RGB or RGBA PNG, such as
    Chromium's screenshots."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat = 8, bytearray()
    width = height = channels = 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            width, height, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and interlace == 0 and color in (2, 6), (depth, color, interlace)
            channels = 3 if color == 2 else 4
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    raw = zlib.decompress(bytes(idat))
    stride = width * channels
    out = bytearray(height * stride)
    prev = bytearray(stride)
    i = 0
    for y in range(height):
        f = raw[i]
        line = bytearray(raw[i + 1:i + 1 + stride])
        i += 1 + stride
        if f == 1:
            for x in range(channels, stride):
                line[x] = (line[x] + line[x - channels]) & 0xFF
        elif f == 2:
            for x in range(stride):
                line[x] = (line[x] + prev[x]) & 0xFF
        elif f == 3:
            for x in range(stride):
                left = line[x - channels] if x >= channels else 0
                line[x] = (line[x] + ((left + prev[x]) >> 1)) & 0xFF
        elif f == 4:
            for x in range(stride):
                a = line[x - channels] if x >= channels else 0
                b = prev[x]
                c = prev[x - channels] if x >= channels else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[x] = (line[x] + pred) & 0xFF
        out[y * stride:(y + 1) * stride] = line
        prev = line
    return width, height, channels, bytes(out)


def count_color(data: bytes, rgb: tuple[int, int, int], tolerance: int = 40) -> int:
    """How many pixels of a PNG are within ``tolerance`` (per channel) of ``rgb``."""
    width, height, channels, px = decode_png(data)
    r0, g0, b0 = rgb
    n = 0
    for k in range(0, width * height * channels, channels):
        if (abs(px[k] - r0) <= tolerance and abs(px[k + 1] - g0) <= tolerance
                and abs(px[k + 2] - b0) <= tolerance):
            n += 1
    return n


@contextmanager
def seeded_server(data_dir: Path, *, env: dict[str, str] | None = None
                  ) -> Iterator[tuple[str, dict[str, Any]]]:
    """The seed graph written into ``data_dir`` and served by a real server: (base URL, what
    ``seed_data_dir`` returned). Fails, never skips, when the browser set-up is missing."""
    why = browser_missing()
    if why:
        import pytest

        pytest.fail(f"browser tests need the set-up: {why}")
    seeded = seed_data_dir(data_dir)
    with run_server(data_dir, env=env) as base:
        yield base, seeded
