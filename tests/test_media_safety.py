"""Stored script through media (issue 16, item 6): a contributor's HTML or SVG never runs as a
page of the app's origin, and the visualizer's API key is out of reach of page scripts.

In-process: the headers of every media answer, the attachment rule, the session cookie's
rules. In a real browser (Debian's chromium under Playwright, against a real server): an
uploaded HTML page that tries to act with the signed-in contributor's rights, served even
inline, runs no script in the app's origin, and direct navigation to it downloads it.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from browser_support import CHROMIUM, CHROMIUM_ARGS, seeded_server
from fastapi.testclient import TestClient
from fixtures_api import KEYS, assert_envelope

from api.deps import SESSION_COOKIE, UI_HEADER

EVIL_HTML = b"""<!doctype html><html><body><script>
try { localStorage.setItem("pwned", document.cookie || "ran"); } catch (e) {}
fetch("/feedback", {method: "POST", credentials: "same-origin",
  headers: {"Content-Type": "application/json", "X-RoboBrain-UI": "1"},
  body: JSON.stringify({target: {handle: "mug"}, verdict: "disapprove"})});
try { parent.postMessage("pwned", "*"); } catch (e) {}
</script></body></html>"""
EVIL_SVG = (b'<svg xmlns="http://www.w3.org/2000/svg"><script>parent.postMessage("pwned", "*")'
            b'</script></svg>')


def upload(client: Any, content: bytes, **form: Any) -> str:
    filename = form.pop("filename", "file.bin")
    ctype = form.pop("content_type", "application/octet-stream")
    r = client.post("/media", files={"file": (filename, content, ctype)}, data=form)
    assert r.status_code == 201, r.text
    return r.json()["key"]


@pytest.mark.parametrize("how", [{"mime": "text/html"}, {"content_type": "text/html"},
                                 {"filename": "page.html"}, {"filename": "pic.svg"},
                                 {"mime": "application/xhtml+xml"}])
def test_active_media_is_an_attachment_with_nosniff_and_a_sandbox(
        client: TestClient, how: dict[str, str]) -> None:
    key = upload(client, EVIL_HTML, **how)
    r = client.get(f"/media/{key}")
    assert r.status_code == 200 and r.content == EVIL_HTML
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["content-disposition"] == f'attachment; filename="{key}"'
    csp = r.headers["content-security-policy"]
    assert "sandbox" in csp and "default-src 'none'" in csp


def test_images_stay_inline_and_sandboxed(client: TestClient) -> None:
    from browser_support import png

    key = upload(client, png(8, 8, (1, 2, 3)), filename="a.png")
    r = client.get(f"/media/{key}")
    assert r.headers["content-type"] == "image/png"
    assert r.headers["content-disposition"] == "inline"
    assert r.headers["x-content-type-options"] == "nosniff"
    assert "sandbox" in r.headers["content-security-policy"]


def test_session_cookie_is_httponly_and_counts_for_writes_only_from_the_ui(
        keyed_client: TestClient) -> None:
    c = keyed_client
    assert_envelope(c.post("/session", json={"key": "wrong"}), 401)
    assert SESSION_COOKIE not in c.cookies
    r = c.post("/session", json={"key": "contrib-key"})
    assert r.status_code == 200 and r.json() == {
        "role": "contribute", "user": r.json()["user"], "authenticated": True}
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie and "path=/" in cookie
    assert c.get("/session").json()["role"] == "contribute"
    fb = {"target": {"handle": "cup"}, "verdict": "approve"}
    # the cookie alone (a cross-site form, a media page without script) cannot write
    assert_envelope(c.post("/feedback", json=fb), 401)
    assert c.post("/feedback", json=fb, headers={UI_HEADER: "1"}).status_code in (200, 202)
    # a header key still wins over the cookie
    assert_envelope(c.post("/feedback", json=fb, headers={"X-API-Key": "read-key"}), 403)
    assert c.delete("/session").status_code == 204
    c.cookies.clear()
    assert c.get("/session").json() == {"role": "read", "user": "anonymous",
                                        "authenticated": False}


def test_a_revoked_key_in_a_cookie_reads_as_anonymous(keyed_client: TestClient) -> None:
    keyed_client.cookies.set(SESSION_COOKIE, "revoked-key")
    assert keyed_client.get("/session").json()["authenticated"] is False
    assert keyed_client.get("/stats").status_code == 200  # anonymous read, not a 401


# -- in a real browser -------------------------------------------------------------------
@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    # HTML inline on purpose: the sandboxing CSP alone must stop its script
    env = {"ROBOBRAIN_API_KEYS": json.dumps(KEYS), "ROBOBRAIN_ANONYMOUS_ROLE": "read",
           "ROBOBRAIN_MEDIA_INLINE_TYPES": json.dumps(["image/png", "text/html"])}
    with seeded_server(tmp_path_factory.mktemp("media-safety") / "data", env=env) as (base, _):
        h = {"X-API-Key": "contrib-key"}
        keys = {}
        for name, body, mime in (("html", EVIL_HTML, "text/html"),
                                 ("svg", EVIL_SVG, "image/svg+xml")):
            r = httpx.post(base + "/media", files={"file": ("x", body, mime)}, headers=h)
            assert r.status_code == 201, r.text
            keys[name] = r.json()["key"]
        yield {"base": base, **keys}


def _disapprovals(base: str) -> int:
    node = httpx.get(base + "/nodes/mug").json()["node"]
    return int(node.get("feedback", {}).get("disapprove", 0) or node.get("disapprovals", 0))


@pytest.mark.timeout(180)
def test_uploaded_html_runs_no_script_in_the_apps_origin(served: dict[str, Any]) -> None:
    from playwright.sync_api import sync_playwright

    base = served["base"]
    before = httpx.get(base + "/nodes/mug").json()["node"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            page = browser.new_page()
            page.goto(base + "/ui/")
            signed = page.evaluate("""async () => (await fetch('/session', {method: 'POST',
                headers: {'Content-Type': 'application/json'},
                body: JSON.stringify({key: 'contrib-key'})})).json()""")
            assert signed["role"] == "contribute"
            # the key is nowhere a script can read it
            assert "contrib-key" not in page.evaluate("document.cookie")
            assert "contrib-key" not in page.evaluate("JSON.stringify(localStorage)")
            page.evaluate("""() => { window.messages = [];
                window.addEventListener('message', (e) => window.messages.push(e.data)); }""")

            def frame_runs(attrs: str) -> bool:
                """Load a frame and say whether its script ran: wait for its load event (an
                attachment fires none: then at most 2.5 s), and a little for its message."""
                page.evaluate(f"""() => new Promise((done) => {{
                    window.messages = [];
                    const f = document.createElement('iframe'); {attrs};
                    f.onload = () => setTimeout(done, 300);
                    setTimeout(done, 2500);
                    document.body.appendChild(f); }})""")
                return "pwned" in page.evaluate("window.messages")

            # the control: the same page as same-origin srcdoc does run (the check can fail)
            src = json.dumps(EVIL_SVG.decode())
            assert frame_runs(f"f.srcdoc = {src}")
            assert not frame_runs(f"f.src = '/media/{served['html']}'")
            assert not frame_runs(f"f.src = '/media/{served['svg']}'")
            assert page.evaluate("localStorage.getItem('pwned')") is None
            # direct navigation to an SVG (not in the inline list) downloads it
            with page.expect_download() as dl:
                try:
                    page.goto(base + f"/media/{served['svg']}")
                except Exception:  # chromium aborts the navigation that became a download
                    pass
            assert dl.value.url.endswith(served["svg"])
        finally:
            browser.close()
    after = httpx.get(base + "/nodes/mug").json()["node"]
    assert after.get("belief") == before.get("belief"), "the page's feedback went through"
