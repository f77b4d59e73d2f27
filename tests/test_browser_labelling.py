"""The PlanIt labelling page in Debian's chromium against a real server: a contributor opens
the Label page, sees a trajectory's image, marks every segment, sends it, and the label is
stored as a KB document with the contributor and the trajectory id (read back by the API and
by the learner's KB reader)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from browser_support import ARTIFACTS, CHROMIUM, CHROMIUM_ARGS, seeded_server

from api.client import RoboBrainClient
from learners import ClientSink, publish
from learners.planit.labelling import labelling_publication
from planners.navigation.scene import make_dataset


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    data = tmp_path_factory.mktemp("labelling") / "data"
    with seeded_server(data) as (base, _):
        with RoboBrainClient(base) as rb:
            done = publish(labelling_publication(make_dataset(2, seed=7), per_scene=1, seed=7),
                           ClientSink(rb))
        assert done.status == "applied"
        yield {"base": base, "data": data, "handles": list(done.handles)}


@pytest.mark.timeout(180)
def test_a_contributor_labels_a_trajectory_and_the_label_is_stored(served: dict[str, Any]
                                                                   ) -> None:
    from playwright.sync_api import sync_playwright

    base = served["base"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            pg = browser.new_page(viewport={"width": 1400, "height": 900})
            pg.set_default_timeout(20_000)
            pg.goto(base + "/ui/")
            pg.click("#label-button")
            pg.locator("#label-tasks li").first.wait_for()
            assert pg.locator("#label-tasks li").count() == len(served["handles"])
            trajectory = pg.locator("#label-trajectory").text_content()
            assert trajectory in served["handles"]
            # the trajectory's picture came from the media store and was drawn
            pg.wait_for_function(
                "() => { const i = document.getElementById('label-image');"
                " return i && i.complete && i.naturalWidth > 100; }")
            # the short animation: a robot moving along the trajectory (a GIF), and back
            pg.click("#label-play")
            pg.wait_for_function(
                "() => { const i = document.getElementById('label-image');"
                " return i.dataset.shows === 'animation' && i.complete && i.naturalWidth > 100; }")
            assert pg.locator("#label-play").text_content() == "Still"
            pg.click("#label-play")
            segments = pg.locator("#label-segments .seg").count()
            assert segments == 5
            send = pg.locator("#label-submit")
            chosen = ["good", "bad", "neutral", "good", "good"]
            for i, word in enumerate(chosen):
                assert send.is_disabled()  # every segment needs a label first
                pg.click(f"#label-segments button[data-segment='{i}'][data-label='{word}']")
            pg.fill("#label-contributor", "grace")
            send.click()
            msg = pg.locator("#label-msg[data-status='applied']")
            msg.wait_for()
            assert "by grace" in msg.text_content()
            doc_id = msg.get_attribute("data-id")
            assert pg.locator(f"#label-tasks li.done[data-trajectory='{trajectory}']").count() == 1
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            pg.screenshot(path=str(ARTIFACTS / "labelling.png"))  # for a look, never committed
            # a link to /ui/#label opens the page directly (and opens no node named 'label')
            pg.goto(base + "/ui/#label")
            pg.reload()
            pg.locator("#label-tasks li").first.wait_for()
            assert pg.locator("#status").text_content() == ""
        finally:
            browser.close()
    stored = httpx.get(base + "/labels", params={"trajectory": trajectory}).json()["labels"]
    assert [(s["id"], s["contributor"], s["labels"], s["status"]) for s in stored] == [
        (doc_id, "grace", chosen, "applied")]
    # and the learner reads it from the KB, with the waypoints the contributor saw
    from engine.kb import KB
    from engine.runtime import KB_FILE
    from learners.planit.labelling import kb_labels

    kb = KB(Path(served["data"]) / KB_FILE)
    try:
        contributed = kb_labels(kb)
    finally:
        kb.close()
    assert contributed.contributors == ("grace",)
    [labs] = contributed.labels.values()
    assert [lab.labels for lab in labs] == [tuple(chosen)] and len(labs[0].bad_points()) > 0
