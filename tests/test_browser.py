"""The web visualizer in a real browser: Debian's chromium (headless, software WebGL) under
Playwright, against the real API server on a loopback port, seeded with a small graph
around a 'mug'.

A contributor searches "mug", expands it by clicking the node in the WebGL canvas, approves
an edge and sees its belief rise, runs an RQL query in the console and sees the answer
highlighted in the graph; and opens the whole-graph overview. Screenshots go to bench/out/.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from browser_support import (
    ARTIFACTS,
    CHROMIUM,
    CHROMIUM_ARGS,
    count_color,
    seeded_server,
)

HIGHLIGHT = (0xE8, 0x17, 0x5D)  # ui/src/graphview.js HIGHLIGHT
OBJECT_COLOR = (0x86, 0xBC, 0xB6)  # ui/src/graphview.js typeColor('Object')
pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    with seeded_server(tmp_path_factory.mktemp("browser") / "data") as (base, seeded):
        yield {"base": base, **seeded}


@pytest.fixture(scope="module")
def browser(server: dict[str, Any]) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


@pytest.fixture
def page(browser: Any, server: dict[str, Any]) -> Iterator[Any]:
    ctx = browser.new_context(viewport={"width": 1400, "height": 900})
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.set_default_timeout(20_000)
    pg.goto(server["base"] + "/")
    pg.wait_for_selector("body[data-ready='1']")
    yield pg
    ctx.close()
    assert not errors, f"errors in the page: {errors}"


def settle(pg: Any) -> None:
    """Wait until no request of the app is in flight and sigma has drawn a frame."""
    pg.wait_for_function("window.robobrain && window.robobrain.busy() === 0")
    pg.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


def search_and_open(pg: Any, query: str, handle: str) -> None:
    pg.fill("#search", query)
    pg.wait_for_selector(f"#search-results li[data-handle='{handle}']")
    pg.click(f"#search-results li[data-handle='{handle}']")
    pg.wait_for_function(f"document.getElementById('node-handle')?.textContent === '{handle}'")
    settle(pg)


# True once the camera has stopped and the node is drawn where it was on the frame before
# (polled once per animation frame; wait_for_function does not await a promise).
CAMERA_STILL = """h => {
  const cam = robobrain.app.view.sigma.getCamera();
  const p = robobrain.screenPosition(h), last = window.__rbLastPos;
  window.__rbLastPos = p;
  return !cam.isAnimated() && p !== null && last != null && last.x === p.x && last.y === p.y;
}"""


def camera_still(pg: Any, handle: str) -> dict[str, float]:
    """Wait until the camera animation has ended (not a fixed sleep); where ``handle`` is."""
    assert pg.evaluate(f"robobrain.hasNode('{handle}')"), f"{handle} is not in the graph"
    pg.evaluate("window.__rbLastPos = null")
    pg.wait_for_function(CAMERA_STILL, arg=handle, polling="raf")
    return pg.evaluate(f"robobrain.screenPosition('{handle}')")


def click_node(pg: Any, handle: str) -> None:
    """A real mouse click where sigma draws the node (its WebGL picking decides the hit)."""
    pos = camera_still(pg, handle)
    pg.mouse.click(pos["x"], pos["y"])


def edge_row(pg: Any, src: str, type_: str, dst: str) -> Any:
    return pg.locator(f"#edge-list li[data-src='{src}'][data-type='{type_}'][data-dst='{dst}']")


def assert_rql_answers(base: str) -> None:
    """RQL is part of the API: an answer other than 200 (a 503 from a store failure, too) is
    a failure of the test, never a skip."""
    r = httpx.post(f"{base}/rql", json={"program": "fetch({handle: 'mug'})"}, timeout=10)
    assert r.status_code == 200, f"POST /rql answered {r.status_code}: {r.text[:500]}"


def test_search_expand_approve_and_rql(page: Any, server: dict[str, Any]) -> None:
    pg = page
    ARTIFACTS.mkdir(parents=True, exist_ok=True)

    # search "mug": the hit opens the node panel and draws the node
    search_and_open(pg, "mug", "mug")
    assert pg.text_content("#node-type") == "Object"
    assert pg.evaluate("robobrain.graphSize().nodes") == 1
    sources = pg.locator("#panel a.feed-link")
    assert sources.count() == 2  # two feeds asserted it: provenance links to both
    assert sources.first.get_attribute("href").startswith("/feeds/")
    feed = httpx.get(server["base"] + sources.first.get_attribute("href"), timeout=10)
    assert feed.status_code == 200 and feed.json()["status"] == "applied"
    thumb = pg.locator("#panel .thumbs img")
    assert thumb.count() == 1
    pg.wait_for_function("document.querySelector('#panel .thumbs img').naturalWidth === 64")

    # expand it: click the node in the canvas, its neighbors appear around it
    click_node(pg, "mug")
    pg.wait_for_function("(document.body.dataset.expanded || '').split(' ').includes('mug')")
    settle(pg)
    size = pg.evaluate("robobrain.graphSize()")
    assert size["nodes"] == 11 and size["edges"] == 10, size  # mug, 10 neighbors, 10 edges
    for h in ("cup", "ceramic", "fragile", "human", "kitchen"):
        assert pg.evaluate(f"robobrain.hasNode('{h}')"), h

    # approve an edge: its belief rises, in the panel and on the graph's edge
    row = edge_row(pg, "mug", "IsTypeOf", "cup")
    before = float(row.locator(".edge-belief").text_content())
    row.locator("button.approve").click()
    pg.wait_for_function(
        "b => { const el = document.querySelector(\"#edge-list li[data-src='mug']"
        "[data-type='IsTypeOf'][data-dst='cup'] .edge-belief\"); "
        "return el && parseFloat(el.textContent) > b; }", arg=before)
    after = float(edge_row(pg, "mug", "IsTypeOf", "cup").locator(".edge-belief").text_content())
    assert after > before
    assert "belief" in pg.text_content("#panel .panel-msg")
    api_edge = httpx.get(server["base"] + "/nodes/mug?limit=50", timeout=10).json()
    (edge,) = [e for e in api_edge["edges"] if (e["type"], e["dst"]) == ("IsTypeOf", "cup")]
    assert edge["approvals"] == 1 and abs(edge["belief"] - after) < 1e-3
    graph_belief = pg.evaluate("robobrain.app.view.explore.getEdgeAttribute("
                               "'mug\\u0001IsTypeOf\\u0001cup', 'belief')")
    assert abs(graph_belief - edge["belief"]) < 1e-9

    # the RQL console: the answer shows as a table and is highlighted in the graph
    assert_rql_answers(server["base"])
    pg.fill("#rql-program", "fetch({handle: 'mug'}) -> ['HasAttribute'] -> (v)")
    pg.click("#rql-run")
    pg.wait_for_function("(document.body.dataset.highlighted || '') !== ''")
    settle(pg)
    camera_still(pg, "fragile")  # the camera moves to the answer
    rows = pg.locator("#rql-table tbody tr")
    assert rows.count() == 2
    assert sorted(pg.locator("#rql-table tbody .node-ref").all_text_contents()) == [
        "fragile", "graspable"]
    assert pg.evaluate("robobrain.highlighted()") == ["fragile", "graspable"]
    shot = pg.screenshot(path=str(ARTIFACTS / "ui-explore.png"))
    assert count_color(shot, HIGHLIGHT, tolerance=30) > 100, "no highlighted node was drawn"


def test_rql_records_and_errors(page: Any, server: dict[str, Any]) -> None:
    pg = page
    assert_rql_answers(server["base"])
    # a record per match: columns per variable; nodes and edges of the answer are highlighted
    pg.fill("#rql-program", "fetch(({handle: 'human'}) -> [e] -> (v))")
    pg.keyboard.press("Control+Enter")  # the console runs on Ctrl+Enter too
    pg.wait_for_function("document.getElementById('rql-status').dataset.rows === '2'")
    settle(pg)
    heads = pg.locator("#rql-table thead th").all_text_contents()
    assert heads == ["#", "e", "v"]
    assert pg.evaluate("robobrain.highlighted()") == ["glass", "human", "mug"]
    assert pg.evaluate("robobrain.app.view.highlightEdges.has('human\\u0001CanUse\\u0001mug')")
    assert pg.evaluate("robobrain.app.view.explore.hasEdge('human\\u0001CanUse\\u0001glass')")
    # clicking a row opens its node
    pg.locator("#rql-table tbody tr").first.click()
    pg.wait_for_function("['mug', 'glass'].includes(document.getElementById('node-handle')"
                         "?.textContent)")
    # a bad program: the error shows where, with the closest edge type
    pg.fill("#rql-program", "fetch({handle: 'mug'}) -> ['HasAtribute'] -> (v)")
    pg.click("#rql-run")
    err = pg.locator("#rql-error")
    err.wait_for()
    text = err.text_content()
    assert "line 1, column 28" in text and "HasAttribute" in text and "^" in text
    assert pg.locator("#rql-table tbody tr").count() == 0


def test_show_more_and_edit_edges(page: Any, server: dict[str, Any]) -> None:
    pg = page
    # 'kitchen' has 41 edges: the explorer adds them a page (25) at a time
    search_and_open(pg, "kitchen", "kitchen")
    click_node(pg, "kitchen")
    pg.wait_for_function("(document.body.dataset.expanded || '').split(' ').includes('kitchen')")
    settle(pg)
    assert pg.evaluate("robobrain.graphSize().nodes") == 26
    assert pg.locator("#edge-list li").count() == 25
    pg.click("#show-more")
    pg.wait_for_function("document.querySelectorAll('#edge-list li').length === 41")
    settle(pg)
    assert pg.evaluate("robobrain.graphSize().nodes") == 42
    assert pg.locator("#show-more").count() == 0

    # add an edge from the panel, then delete it (two clicks)
    pg.select_option("#add-edge-type", "HasPart")
    pg.select_option("#add-edge-dir", "out")
    pg.fill("#add-edge-other", "mug")
    pg.click("#add-edge-submit")
    row = edge_row(pg, "kitchen", "HasPart", "mug")
    row.wait_for()
    assert pg.evaluate("robobrain.app.view.explore.hasEdge('kitchen\\u0001HasPart\\u0001mug')")
    r = httpx.get(server["base"] + "/nodes/kitchen?type=HasPart", timeout=10).json()
    assert [(e["src"], e["dst"]) for e in r["edges"]] == [("kitchen", "mug")]
    row.locator("button.delete").click()
    row.locator("button.delete").click()
    pg.wait_for_function("!document.querySelector(\"#edge-list li[data-type='HasPart']\")")
    settle(pg)
    assert not pg.evaluate("robobrain.app.view.explore.hasEdge('kitchen\\u0001HasPart\\u0001mug')")
    r = httpx.get(server["base"] + "/nodes/kitchen?type=HasPart", timeout=10).json()
    assert r["edges"] == []


def test_overview(page: Any, server: dict[str, Any]) -> None:
    pg = page
    pg.click("#mode-overview")
    pg.wait_for_selector("body[data-overview='ready']")
    settle(pg)
    assert pg.evaluate("robobrain.mode()") == "overview"
    size = pg.evaluate("robobrain.graphSize()")
    stats = httpx.get(server["base"] + "/stats", timeout=10).json()
    assert size == {"nodes": stats["nodes"], "edges": stats["edges"]}, size
    assert pg.text_content("#status").startswith(
        f"overview: {stats['nodes']} nodes, {stats['edges']} edges · layout ")
    # every node sits where the server's layout put it, with its type
    ov = httpx.get(server["base"] + "/graph/overview", timeout=10).json()
    drawn = pg.evaluate("""() => { const g = robobrain.app.view.overviewGraph; const out = {};
        g.forEachNode((h, a) => { out[h] = [a.x, a.y, a.kind]; }); return out; }""")
    n = ov["nodes"]
    expected = {h: [n["x"][i], -n["y"][i], ov["node_types"][n["type"][i]]]
                for i, h in enumerate(n["handle"])}
    assert drawn == expected
    # and the canvas shows them: the 'Object' color (ui/src/graphview.js PALETTE[10]) is drawn
    shot = pg.screenshot(path=str(ARTIFACTS / "ui-overview.png"))
    assert count_color(shot, OBJECT_COLOR, tolerance=12) > 50, "no Object node was drawn"
    # clicking a node in the overview opens its panel, and "Explore from here" expands it
    click_node(pg, "kitchen")
    pg.wait_for_function("document.getElementById('node-handle')?.textContent === 'kitchen'")
    pg.click("#explore-here")
    pg.wait_for_function("(document.body.dataset.expanded || '').split(' ').includes('kitchen')")
    assert pg.evaluate("robobrain.mode()") == "explore"
    assert pg.evaluate("robobrain.graphSize()")["nodes"] < stats["nodes"]
    # back to the overview: the same whole graph again
    pg.click("#mode-overview")
    settle(pg)
    assert pg.evaluate("robobrain.mode()") == "overview"
    assert pg.evaluate("robobrain.graphSize()") == size


def test_ui_is_served(server: dict[str, Any]) -> None:
    base = server["base"]
    r = httpx.get(base + "/", follow_redirects=False, timeout=10)
    assert r.status_code in (307, 308) and r.headers["location"] == "/ui/"
    r = httpx.get(base + "/ui/", timeout=10)
    assert r.status_code == 200 and "vendor/robobrain-ui.js" in r.text
    assert httpx.get(base + "/ui/vendor/robobrain-ui.js", timeout=10).status_code == 200
    r = httpx.get(base + "/ui/nope.js", timeout=10)
    assert r.status_code == 404 and r.json()["error"]["type"] == "not_found"


def test_artifacts_dir_is_ignored() -> None:
    import subprocess

    out = subprocess.run(["git", "check-ignore", "-q", str(Path(ARTIFACTS) / "x.png")],
                         cwd=ARTIFACTS.parents[1], capture_output=True)
    assert out.returncode in (0, 128)  # ignored (or not a git checkout at all)
