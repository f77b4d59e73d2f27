"""Screenshot: the node panel of ``mug.n.04`` with its render thumbnails and its point-cloud
preview (issue 14's figure).

Ingests pybullet_data models through the KB into a fresh data dir (``robobrain ingest
pybullet``'s code path), serves it, opens the node in Debian's chromium (headless) and writes
the panel's screenshot. It also prints the bytes the panel fetched for its thumbnails next to
the bytes of the full renders (the baseline, same run).

    .venv/bin/python bench/ui_thumbnails.py [--model mug --model teddy ...] [--node mug.n.04]
        [--views 4] [--size 256] [--out bench/out/ui_thumbnails.png]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from browser_support import CHROMIUM, CHROMIUM_ARGS, browser_missing, run_server  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", action="append", help="mapping model names (default: mug)")
    ap.add_argument("--node", default="mug.n.04", help="the node whose panel is shot")
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--size", type=int, default=256, help="render size in pixels")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "out" / "ui_thumbnails.png")
    args = ap.parse_args(argv)
    why = browser_missing()
    if why:
        print(f"cannot take the screenshot: {why}", file=sys.stderr)
        return 1
    import httpx
    from playwright.sync_api import sync_playwright

    from engine.media import open_media
    from engine.runtime import Engine
    from engine.settings import Settings
    from ingest.pybullet_objects import ingest_pybullet

    with tempfile.TemporaryDirectory() as tmp:
        data_dir = Path(tmp) / "data"
        settings = Settings(data_dir=data_dir, starter_knowledge="none")
        engine = Engine(settings)
        try:
            pub = ingest_pybullet(engine, open_media(settings), names=args.model or ["mug"],
                                  views=args.views, size=args.size, apply=True)
            node = engine.store.get_nodes([args.node]).get(args.node)
        finally:
            engine.close()
        if node is None:
            print(f"{args.node} is not in the ingested graph ({', '.join(pub.handles)})",
                  file=sys.stderr)
            return 1
        with run_server(data_dir) as base, sync_playwright() as p:
            full = sum(len(httpx.get(f"{base}/media/{k}").content) for k in node.media)
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                        headless=True)
            try:
                pg = browser.new_page(viewport={"width": 1400, "height": 900})
                thumbs: list[int] = []
                pg.on("response", lambda r: thumbs.append(len(r.body()))
                      if "/thumbnail" in r.url else None)
                pg.goto(f"{base}/ui/#{args.node}")
                pg.wait_for_function("document.getElementById('node-handle')?.textContent === "
                                     f"'{args.node}'")
                pg.wait_for_function("[...document.querySelectorAll('#panel .thumbs img')]"
                                     ".every(i => i.complete && i.naturalWidth > 0)")
                pg.wait_for_selector("#pointcloud-preview[data-points]")  # the 3D shape drawn
                args.out.parent.mkdir(parents=True, exist_ok=True)
                pg.locator("#panel").screenshot(path=str(args.out))
            finally:
                browser.close()
    print(f"{args.node}: {len(node.media)} renders of {args.size} px; the panel fetched "
          f"{len(thumbs)} thumbnails, {sum(thumbs):,} bytes, against {full:,} bytes for the "
          f"full renders ({sum(thumbs) / full:.2f}x)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
