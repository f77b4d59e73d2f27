"""The graph view shows media (issue 14 item 5), in Debian's chromium against a real server:
after ``robobrain ingest pybullet`` of the mug, its Image nodes are drawn as their renders (the
red mug's pixels where the node is), and hovering a node with media shows its thumbnail
(GET /media/{key}/thumbnail) in a tooltip; a medium that is no image (the point cloud's npz)
shows none."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from browser_support import CHROMIUM, CHROMIUM_ARGS, browser_missing, count_color, run_server
from test_browser_multimodal import ingest_models

VIEWS = 3
RED = (200, 40, 40)  # the mug's colour in its renders

STILL = """h => {
  const cam = robobrain.app.view.sigma.getCamera();
  const p = robobrain.screenPosition(h), last = window.__rbLastPos;
  window.__rbLastPos = p;
  return !cam.isAnimated() && p !== null && last != null && last.x === p.x && last.y === p.y;
}"""


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    why = browser_missing()
    if why:
        pytest.fail(f"browser tests need the set-up: {why}")
    data_dir = tmp_path_factory.mktemp("media-hover") / "data"
    ingest_models(data_dir, ["mug"], views=VIEWS)
    with run_server(data_dir) as base:
        yield base


def _still(pg: Any, handle: str) -> dict[str, float]:
    """Where ``handle`` is drawn, once the camera has stopped (polled per frame)."""
    pg.evaluate("window.__rbLastPos = null")
    pg.wait_for_function(STILL, arg=handle, polling="raf")
    return pg.evaluate(f"robobrain.screenPosition('{handle}')")


def _nodes(pg: Any, kind: str) -> list[dict[str, Any]]:
    return pg.evaluate("k => robobrain.app.view.explore.filterNodes((n, a) => a.kind === k)"
                       ".map(n => ({handle: n, ...robobrain.app.view.explore"
                       ".getNodeAttributes(n)}))", kind)


@pytest.mark.timeout(180)
def test_media_nodes_are_pictures_and_hover_shows_thumbnails(served: str) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            pg = browser.new_page(viewport={"width": 1400, "height": 900})
            errors: list[str] = []
            pg.on("pageerror", lambda e: errors.append(str(e)))
            pg.set_default_timeout(20_000)
            pg.goto(served + "/ui/#mug.n.04")
            pg.wait_for_function("document.getElementById('node-handle')?.textContent === "
                                 "'mug.n.04'")
            pg.wait_for_function("window.robobrain && window.robobrain.busy() === 0")
            images = _nodes(pg, "Image")
            assert len(images) == VIEWS and all(n["picture"] == n["thumb"] for n in images)
            # each Image node is drawn as its render: the red mug where the node is
            pg.wait_for_function(f"document.getElementById('graph').dataset.pictures === "
                                 f"'{VIEWS}'")
            for n in images:
                pos = _still(pg, n["handle"])
                shot = pg.screenshot(clip={"x": pos["x"] - 12, "y": pos["y"] - 12,
                                           "width": 24, "height": 24})
                assert count_color(shot, RED, tolerance=60) > 15, n["handle"]
            # hovering a render shows its thumbnail (96 px) beside it
            tip = pg.locator("#graph-thumb")
            target = images[0]["handle"]
            pos = _still(pg, target)
            pg.mouse.move(pos["x"], pos["y"])
            pg.wait_for_function("(() => { const t = document.getElementById('graph-thumb');"
                                 " const i = t && t.querySelector('img'); return !t.hidden && i"
                                 " && i.complete && i.naturalWidth === 96; })()")
            hovered = tip.get_attribute("data-node")
            key = next(n["thumb"] for n in images + _nodes(pg, "Concept")
                       if n["handle"] == hovered)
            assert tip.locator("img").get_attribute("src") == f"/media/{key}/thumbnail?size=96"
            assert count_color(tip.screenshot(), RED, tolerance=60) > 200
            pg.mouse.move(5, 890)  # off the node: the tooltip goes
            pg.wait_for_function("document.getElementById('graph-thumb').hidden")
            # the point cloud's medium is no image: its thumbnail is refused, no tooltip stays
            [cloud] = _nodes(pg, "PointCloud")
            assert cloud["thumb"] and "picture" not in cloud
            pos = _still(pg, cloud["handle"])
            pg.mouse.move(pos["x"], pos["y"])
            pg.wait_for_function("document.getElementById('graph-thumb').hidden && "
                                 "!document.querySelector('#graph-thumb img')")
            assert not errors, errors
        finally:
            browser.close()
