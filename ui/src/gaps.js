// The work list (docs/golden.md): feeds held by a golden query, with the reason and an
// approve button (admins), and the most-asked questions the graph answered empty, each with
// an "answer" link that opens the node it asked about with the add-edge form pre-filled, or a
// feed form pre-filled when there is no such node.

import * as api from "./api.js";
import { h } from "./dom.js";

const STYLE = `
#worklist { position: absolute; top: 8px; left: 8px; width: 430px; max-height: calc(100% - 16px);
  overflow: auto; background: #fff; border: 1px solid #d0d7de; border-radius: 6px; padding: 8px 12px 12px;
  box-shadow: 0 4px 14px rgba(0,0,0,.12); z-index: 5; font-size: 13px; }
#worklist h3 { margin: 10px 0 4px; font-size: 12px; text-transform: uppercase; color: #57606a; }
#worklist li { margin: 6px 0; padding: 4px 0; border-bottom: 1px solid #eee; list-style: none; }
#worklist ul { padding: 0; margin: 0; }
#worklist .mono { font-family: ui-monospace, monospace; font-size: 12px; overflow-wrap: anywhere; }
#worklist .why { color: #8a4b00; }
#worklist button { margin: 3px 6px 0 0; }
#worklist textarea { width: 100%; height: 140px; font-family: ui-monospace, monospace; font-size: 12px; }
`;

export class WorkList {
  constructor(app) {
    this.app = app;
    this.root = null;
    this.answering = null; // the gap whose answer the node panel is pre-filled for
    this.loads = 0; // refreshes started: only the newest one may redraw the lists
    const style = document.createElement("style");
    style.textContent = STYLE;
    document.head.append(style);
    const button = h("button", { type: "button", id: "worklist-button",
      title: "Held feeds and the most-asked unanswered questions", onclick: () => this.toggle() }, "Work list");
    const key = document.getElementById("key-button");
    if (key) key.before(button);
  }

  get shown() {
    return Boolean(this.root && !this.root.hidden);
  }

  toggle() {
    if (this.shown) {
      this.root.hidden = true;
      return;
    }
    if (!this.root) {
      this.root = h("section", { id: "worklist", "aria-label": "work list" });
      document.getElementById("stage").append(this.root);
    }
    this.root.hidden = false;
    this.refresh();
  }

  /** Load both lists again (after an edit or a feed, so an answered question goes). */
  async refresh() {
    if (!this.shown) return;
    const load = ++this.loads;
    let held = [];
    let gaps = { gaps: [], open: 0 };
    let golden = [];
    let problem = null;
    try {
      [held, gaps, golden] = await Promise.all([api.holds().then((x) => x.holds), api.gaps(20),
        api.golden().then((x) => x.golden)]);
    } catch (e) {
      problem = e.message;
    }
    // an older refresh answering late must not draw over a newer one, and an open feed form
    // (what the contributor typed, and what became of it) outlives the redraw
    if (load !== this.loads) return;
    const form = this.root.querySelector("#gap-feed-form");
    this.root.replaceChildren(
      h("div", {}, h("strong", { text: "Work list" }), " ",
        h("button", { type: "button", id: "worklist-close", onclick: () => this.toggle() }, "Close")),
      problem ? h("div.msg.err", { role: "alert", text: problem }) : "",
      h("h3", { text: `Held feeds (${held.length})` }),
      held.length ? h("ul", { id: "held-list" }, held.map((x) => this._held(x)))
        : h("div.muted", { id: "held-list", text: "no feed is held by a golden query" }),
      h("h3", { text: `Golden queries (${golden.length})` }),
      golden.length ? h("ul", { id: "golden-list" }, golden.map((g) => this._golden(g)))
        : h("div.muted", { id: "golden-list", text: "no golden query guards the feeds" }),
      h("h3", { text: `Unanswered questions (${gaps.open})` }),
      gaps.gaps.length ? h("ul", { id: "gap-list" }, gaps.gaps.map((g) => this._gap(g)))
        : h("div.muted", { id: "gap-list", text: "every question asked has an answer" }),
    );
    if (form) this.root.append(form);
    document.body.dataset.worklist = String(Date.now());
  }

  _held(x) {
    const status = h("span.status", { text: x.status });
    const li = h("li.held", { dataset: { id: x.doc_id } },
      h("a.mono", { href: `${api.feedUrl(x.doc_id)}?body=true`, target: "_blank", rel: "noopener", text: x.doc_id.slice(0, 12) }),
      " · ", status,
      h("div.why", { text: x.reason }),
      h("button.approve", { type: "button", onclick: async (ev) => {
        const btn = ev.currentTarget;
        btn.disabled = true;
        try {
          const out = await api.approveFeed(x.doc_id);
          status.textContent = `approved · ${out.status}`;
          li.dataset.approved = "1";
        } catch (e) {
          li.append(h("div.msg.err", { role: "alert", text: e.message }));
          btn.disabled = false;
        }
      } }, "Approve (admin)"));
    return li;
  }

  _golden(g) {
    const call = g.program.split("\n").pop();
    const params = Object.keys(g.params || {}).length ? ` ${JSON.stringify(g.params)}` : "";
    return h("li.golden", { dataset: { name: g.name, holds: String(g.holds) } },
      h("strong", { text: g.name }), " ", h("span.mono", { text: call + params }),
      h("div.muted", { text: `expects ${JSON.stringify(g.expect)}` }),
      h(g.holds ? "div.holds" : "div.why", { text: g.holds ? "holds now" : `fails now: ${g.fails.join("; ")}` }));
  }

  _gap(g) {
    const params = Object.keys(g.params || {}).length ? ` with ${JSON.stringify(g.params)}` : "";
    return h("li.gap", { dataset: { key: g.key, asked: String(g.asked) } },
      h("div.mono", { text: g.program + params }),
      h("div.muted", { text: `asked ${g.asked}× · ${g.why}` }),
      g.hint ? h("button.answer", { type: "button", onclick: () => this.answer(g) }, "Answer") : "",
      h("button.feed", { type: "button", onclick: () => this.feedForm(g) }, "Submit a feed"));
  }

  /** Open the node the question asked about, with the add-edge form pre-filled. */
  async answer(g) {
    const hint = g.hint || {};
    let handle = hint.node && hint.node.handle;
    if (!handle && hint.node && hint.node.name) {
      const hits = await api.search(hint.node.name, 12).catch(() => []);
      const same = hits.find((x) => (x.name || "").toLowerCase() === hint.node.name.toLowerCase());
      handle = same && same.handle;
    }
    if (!handle) {
      this.feedForm(g);
      return;
    }
    this.answering = g;
    await this.app.openNode(handle, { expand: false });
    const panel = this.app.panel;
    if (panel.handle !== handle) {
      this.feedForm(g);
      return;
    }
    const type = document.getElementById("add-edge-type");
    if (type && hint.edge_type && [...type.options].some((o) => o.value === hint.edge_type)) type.value = hint.edge_type;
    const dir = document.getElementById("add-edge-dir");
    if (dir) dir.value = hint.direction === "in" ? "in" : "out";
    const other = document.getElementById("add-edge-other");
    if (other) {
      other.scrollIntoView({ block: "center" });
      other.focus();
    }
    panel.setMessage(`answering: ${g.program}`, "ok");
    document.body.dataset.answering = g.key;
  }

  /** A feed pre-filled with the node and edge the question asked for. */
  feedForm(g) {
    const hint = g.hint || {};
    const node = hint.node || { name: "" };
    const known = node.handle ? { ref: "asked", handle: node.handle } : { ref: "asked", name: node.name || "", type: hint.node_type || undefined };
    const other = { ref: "answer", name: "", type: hint.other_type || undefined };
    const edge = hint.direction === "in"
      ? { src: "answer", type: hint.edge_type || "", dst: "asked" }
      : { src: "asked", type: hint.edge_type || "", dst: "answer" };
    const feed = { source: "contributor", source_url: "", nodes: [known, other], edges: [edge] };
    const text = h("textarea", { id: "gap-feed", "aria-label": "feed JSON", spellcheck: "false" });
    text.value = JSON.stringify(feed, null, 2);
    const msg = h("div", { id: "gap-feed-msg" });
    const form = h("form", { id: "gap-feed-form", onsubmit: async (ev) => {
      ev.preventDefault();
      try {
        const sent = await api.submitFeed(JSON.parse(text.value));
        msg.replaceChildren(h("div.msg.ok", { text: `feed ${sent.id.slice(0, 12)} submitted` }));
        await this._settled(sent.id, msg);
        this.refresh();
      } catch (e) {
        msg.replaceChildren(h("div.msg.err", { role: "alert", text: e.message }));
      }
    } }, h("div.mono", { text: `answer: ${g.program}` }), text,
    h("button.primary", { type: "submit", id: "gap-feed-submit" }, "Submit feed"), msg);
    this.root.querySelector("#gap-feed-form")?.remove();
    this.root.append(form);
    form.scrollIntoView({ block: "nearest" });
  }

  async _settled(id, msg) {
    for (let i = 0; i < 100; i += 1) {
      const doc = await api.feedStatus(id);
      if (doc.status !== "queued") {
        msg.replaceChildren(h(`div.msg.${doc.status === "applied" ? "ok" : "err"}`,
          { text: `feed ${id.slice(0, 12)}: ${doc.status}${doc.reason ? ` (${doc.reason})` : ""}` }));
        return doc;
      }
      await new Promise((r) => setTimeout(r, 150));
    }
    return null;
  }

  /** Called by the app after an edit: the question being answered may be answered now. */
  edited() {
    if (this.answering) {
      this.answering = null;
      delete document.body.dataset.answering;
    }
    this.refresh();
  }
}
