"""The visualizer's work list (issue 18, items 2 and 3), in Debian's chromium against a real
server: a feed held by a golden query shows why and an admin approves it; the most-asked
unanswered questions are listed, and answering one through the UI (a pre-filled edit, or a
pre-filled feed) removes it."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from browser_support import CHROMIUM, CHROMIUM_ARGS, seeded_server

ENV = {"ROBOBRAIN_API_KEYS": json.dumps({"admin-key": "admin"}),
       "ROBOBRAIN_ANONYMOUS_ROLE": "contribute"}
CUP = "fetch ({handle: 'cup'}) -['HasAttribute']-> (v)"
TEAPOT = "fetch ({name: 'teapot'}) -['HasAffordance']-> (v)"


def settled(base: str, doc_id: str) -> dict[str, Any]:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        doc = httpx.get(f"{base}/feeds/{doc_id}").json()
        if doc["status"] != "queued":
            return doc
        time.sleep(0.1)
    raise AssertionError(f"{doc_id} still queued")


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with seeded_server(tmp_path_factory.mktemp("golden") / "data", env=ENV) as (base, _):
        yield base


@pytest.fixture(scope="module")
def page(served: str) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            pg = browser.new_page(viewport={"width": 1400, "height": 900})
            pg.set_default_timeout(20_000)
            yield pg
        finally:
            browser.close()


def open_worklist(page: Any, base: str) -> None:
    page.goto(base + "/ui/")
    page.wait_for_selector("body[data-ready='1']")
    page.click("#worklist-button")
    page.wait_for_selector("#worklist #gap-list")


@pytest.mark.timeout(180)
def test_a_held_feed_shows_its_reason_and_an_admin_approves_it(served: str, page: Any) -> None:
    base = served
    r = httpx.put(f"{base}/definitions/uses",
                  json={"source": "uses n := fetch ({handle: n}) -['CanUse']-> (v)"})
    assert r.status_code == 200, r.text
    r = httpx.put(f"{base}/golden/human_uses", json={"definition": "uses", "args": ["human"]})
    assert r.status_code == 200 and r.json()["expect"] == {"equals": ["glass", "mug"]}, r.text
    spoon = {"source": "cutlery", "nodes": [{"handle": "human"}, {"handle": "spoon"}],
             "edges": [{"src": "human", "type": "CanUse", "dst": "spoon"}]}
    doc_id = httpx.post(f"{base}/feeds", json=spoon).json()["id"]
    assert settled(base, doc_id)["status"] == "held"

    open_worklist(page, base)
    row = page.locator(f"#held-list li.held[data-id='{doc_id}']")
    row.wait_for()
    assert row.locator(".why").text_content() == (
        "golden 'human_uses' broke: equals: lost nothing, gained ['spoon']")
    assert row.locator(".status").text_content() == "held"
    golden = page.locator("#golden-list li.golden[data-name='human_uses']")
    assert golden.get_attribute("data-holds") == "true"
    assert 'expects {"equals":["glass","mug"]}' in golden.text_content()
    # a contributor may not approve: the answer says so, nothing changes
    row.locator("button.approve").click()
    row.locator(".msg.err").wait_for()
    assert "admin" in row.locator(".msg.err").text_content()
    assert httpx.get(f"{base}/feeds/{doc_id}").json()["status"] == "held"
    # signed in as an admin, the approval applies it
    page.once("dialog", lambda d: d.accept("admin-key"))
    page.click("#key-button")
    page.wait_for_function("document.getElementById('status').textContent.includes('admin')")
    row.locator("button.approve").click()
    page.wait_for_selector(f"#held-list li.held[data-id='{doc_id}'][data-approved='1']")
    assert row.locator(".status").text_content() == "approved · applied"
    assert httpx.get(f"{base}/feeds/{doc_id}").json()["status"] == "applied"
    page.once("dialog", lambda d: d.accept(""))  # sign out again for the next test
    page.click("#key-button")
    page.wait_for_function("document.getElementById('status').textContent.includes('signed out')")


@pytest.mark.timeout(180)
def test_unanswered_questions_are_ranked_and_answering_one_in_the_ui_removes_it(
        served: str, page: Any) -> None:
    base = served
    for program in [CUP, CUP, CUP, TEAPOT]:
        r = httpx.post(f"{base}/rql", json={"program": program})
        assert r.status_code == 200 and r.json()["result"] == [], r.text
    open_worklist(page, base)
    gaps = page.locator("#gap-list li.gap")
    gaps.first.wait_for()
    assert [gaps.nth(i).get_attribute("data-asked") for i in range(gaps.count())] == ["3", "1"]
    assert "'cup'" in gaps.first.text_content() and "asked 3×" in gaps.first.text_content()

    # the edit: the node it asked about opens with the add-edge form pre-filled
    gaps.first.locator("button.answer").click()
    page.wait_for_selector("body[data-answering]")
    assert page.locator("#node-handle").text_content() == "cup"
    assert page.locator("#add-edge-type").input_value() == "HasAttribute"
    assert page.locator("#add-edge-dir").input_value() == "out"
    page.fill("#add-edge-other", "fragile")
    page.click("#add-edge-submit")
    page.wait_for_function("!document.body.dataset.answering")
    page.wait_for_function("document.querySelectorAll('#gap-list li.gap').length === 1")
    assert "teapot" in gaps.first.text_content()
    assert [g["program"] for g in httpx.get(f"{base}/gaps").json()["gaps"]] == [
        "fetch ({name: 'teapot'})-[:'HasAffordance']->(v)"]

    # no 'teapot' node: a feed pre-filled with the node and edge asked for
    gaps.first.locator("button.feed").click()
    text = page.locator("#gap-feed")
    feed = json.loads(text.input_value())
    assert feed["nodes"][0] == {"ref": "asked", "name": "teapot"}
    assert feed["edges"] == [{"src": "asked", "type": "HasAffordance", "dst": "answer"}]
    feed["nodes"][1]["name"] = "pouring"
    text.fill(json.dumps(feed))
    # the lists are drawn again (closing and opening the work list): the typed feed stays
    stamp = page.evaluate("document.body.dataset.worklist")
    page.click("#worklist-close")
    page.click("#worklist-button")
    page.wait_for_function(f"document.body.dataset.worklist !== '{stamp}'")
    assert json.loads(text.input_value())["nodes"][1]["name"] == "pouring"
    page.click("#gap-feed-submit")
    page.wait_for_function(
        "(document.getElementById('gap-feed-msg') || {}).textContent?.includes('applied')")
    page.wait_for_selector("#worklist div#gap-list")  # the empty list's note
    assert httpx.get(f"{base}/gaps").json() == {"gaps": [], "open": 0}
