"""The visualizer shows multimodal knowledge (issue 14), in Debian's chromium against a real
server: opening ``mug.n.04`` after ``robobrain ingest pybullet`` shows its renders as
thumbnails (GET /media/{key}/thumbnail), lists its point cloud among its edges and draws it
(the npz parsed in the page, on a canvas that turns when dragged)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from browser_support import CHROMIUM, CHROMIUM_ARGS, browser_missing, count_color, run_server

VIEWS = 3


def ingest_models(data_dir: Path, names: list[str], *, views: int = VIEWS) -> dict[str, Any]:
    """``names`` of the pybullet mapping ingested into ``data_dir`` through the KB."""
    from engine.media import open_media
    from engine.runtime import Engine
    from engine.settings import Settings
    from ingest.pybullet_objects import ingest_pybullet

    settings = Settings(data_dir=data_dir, starter_knowledge="none")
    engine = Engine(settings)
    try:
        pub = ingest_pybullet(engine, open_media(settings), names=names, views=views,
                              apply=True)
        node = engine.store.get_nodes(["mug.n.04"]).get("mug.n.04")
        [cloud] = [n for n in engine.store.iter_nodes() if n.type == "PointCloud"]
        return {"handles": pub.handles, "media": list(node.media) if node else [],
                "cloud_points": cloud.props["points"]}
    finally:
        engine.close()


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, dict[str, Any]]]:
    why = browser_missing()
    if why:
        pytest.fail(f"browser tests need the set-up: {why}")
    data_dir = tmp_path_factory.mktemp("multimodal") / "data"
    seeded = ingest_models(data_dir, ["mug"])
    with run_server(data_dir) as base:
        yield base, seeded


@pytest.mark.timeout(180)
def test_mug_panel_shows_its_renders_and_point_cloud(served: tuple[str, dict[str, Any]]
                                                      ) -> None:
    from playwright.sync_api import sync_playwright

    base, seeded = served
    assert len(seeded["media"]) == VIEWS
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            pg = browser.new_page(viewport={"width": 1400, "height": 900})
            pg.set_default_timeout(20_000)
            pg.goto(base + "/ui/#mug.n.04")
            pg.wait_for_function("document.getElementById('node-handle')?.textContent === "
                                 "'mug.n.04'")
            thumbs = pg.locator("#panel .thumbs img")
            assert thumbs.count() == VIEWS
            srcs = [thumbs.nth(i).get_attribute("src") for i in range(VIEWS)]
            assert sorted(srcs) == sorted(f"/media/{k}/thumbnail?size=96"
                                          for k in seeded["media"])
            # every thumbnail loaded (96 px: the 128 px render scaled down by the server)
            pg.wait_for_function("[...document.querySelectorAll('#panel .thumbs img')]"
                                 ".every(i => i.complete && i.naturalWidth === 96)")
            # the renders show the red mug: the panel's pixels hold its red
            shot = pg.locator("#panel .thumbs").screenshot()
            assert count_color(shot, (200, 40, 40), tolerance=60) > 200
            for type_ in ("HasAppearance", "Has3DShape"):
                row = pg.locator(f"#edge-list li[data-src='mug.n.04'][data-type='{type_}']")
                row.first.wait_for()
                assert row.count() == (VIEWS if type_ == "HasAppearance" else 1)
            cloud = pg.locator("#edge-list li[data-type='Has3DShape']")
            assert cloud.get_attribute("data-dst").startswith("pybullet.mug.cloud@")
            # the point cloud's preview: its npz parsed in the page and drawn on a canvas
            pg.wait_for_selector("#pointcloud-preview[data-points]")
            preview = pg.locator("#pointcloud-preview")
            assert preview.get_attribute("data-points") == str(seeded["cloud_points"])
            drawn = preview.screenshot()
            assert count_color(drawn, (60, 120, 200), tolerance=60) > 300  # the dots
            before = pg.evaluate("document.getElementById('pointcloud-preview').toDataURL()")
            box = preview.bounding_box()
            pg.mouse.move(box["x"] + 60, box["y"] + 100)
            pg.mouse.down()
            pg.mouse.move(box["x"] + 160, box["y"] + 100, steps=5)
            pg.mouse.up()
            after = pg.evaluate("document.getElementById('pointcloud-preview').toDataURL()")
            assert after != before  # dragging turns it
        finally:
            browser.close()
