"""The node panel shows each edge's evidence (issue 9, item 2: per-edge provenance): the
source, the back pointer (`source_url`, linked only when it is http(s)) and the keywords of
every feed that asserted it, in Debian's chromium against a real server."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from browser_support import CHROMIUM, CHROMIUM_ARGS, seeded_server

LEGACY = {"feedtype": "Object Affordance", "text": "A #human can use a #mug.",
          "source_text": "Kitchen lab", "source_url": "http://example.org/kitchen/7",
          "keywords": ["kitchen", "breakfast"], "graphStructure": ["can_use: #0 ->#1"]}
HOSTILE = {**LEGACY, "text": "A #sommelier can use a #decanter.",
           "source_url": "javascript:alert(1)", "keywords": ["wine"]}


def submit_and_wait(base: str, feed: dict[str, Any], timeout_s: float = 60.0) -> str:
    r = httpx.post(base + "/feeds", json=feed)
    assert r.status_code in (200, 201, 202), r.text
    doc_id = r.json()["id"]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = httpx.get(base + f"/feeds/{doc_id}").json()["status"]
        if status != "queued":
            assert status == "applied", status
            return doc_id
        time.sleep(0.1)
    raise AssertionError(f"feed {doc_id} still queued after {timeout_s} s")


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    with seeded_server(tmp_path_factory.mktemp("evidence") / "data") as (base, _):
        yield {"base": base, "legacy": submit_and_wait(base, LEGACY),
               "hostile": submit_and_wait(base, HOSTILE)}


@pytest.mark.timeout(180)
def test_the_panel_shows_each_edges_source_url_and_keywords(served: dict[str, Any]) -> None:
    from playwright.sync_api import sync_playwright

    base = served["base"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            pg = browser.new_page(viewport={"width": 1400, "height": 900})
            pg.set_default_timeout(20_000)
            pg.goto(base + "/ui/#human.concept")  # legacy hashtags are Concepts
            rows = pg.locator("#edge-list li[data-type='CanUse']")
            rows.first.wait_for()
            texts = rows.all_text_contents()
            mug = [t for t in texts if "kitchen, breakfast" in t]
            assert mug, texts
            link = pg.locator("#edge-list .evidence a.source-url").first
            assert link.get_attribute("href") == "http://example.org/kitchen/7"
            # a javascript: back pointer is shown as text, never as a link
            hit = httpx.get(base + "/search", params={"q": "sommelier"}).json()
            handle = next(h["handle"] for h in hit["hits"] if h["name"] == "sommelier")
            pg.goto(base + f"/ui/#{handle}")
            pg.reload()
            row = pg.locator("#edge-list li[data-type='CanUse']").first
            row.wait_for()
            assert "javascript:alert(1)" in row.text_content()
            hrefs = pg.locator("#panel a").evaluate_all("(as) => as.map((a) => a.href)")
            assert not [h for h in hrefs if h.startswith("javascript:")], hrefs
        finally:
            browser.close()
