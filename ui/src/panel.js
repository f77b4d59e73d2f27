// The node panel: what a node is (name, handle, type, belief, props), where it came from
// (source feeds, media), its edges page by page, feedback buttons and graph edits.

import * as api from "./api.js";
import { beliefBar, debounce, fmtBelief, h } from "./dom.js";
import { shapePreview } from "./pointcloud.js";

// Panel thumbnails come from GET /media/{key}/thumbnail (a small PNG, cached by content key):
// a node with a dozen renders or camera JPEGs then costs kilobytes, not megabytes.
const THUMB_PX = 96;

function thumbnailUrl(ref, url) {
  const key = typeof ref === "string" ? ref : ref.key;
  if (!key || (typeof ref === "object" && ref.url)) return url;
  return `/media/${encodeURIComponent(key)}/thumbnail?size=${THUMB_PX}`;
}

export class NodePanel {
  constructor(root, app) {
    this.root = root;
    this.app = app;
    this.handle = null;
    this.page = null; // accumulated neighborhood of the shown node
  }

  hide() {
    this.root.hidden = true;
    this.handle = null;
    this.page = null;
  }

  /** Show `nb` (a normalized neighborhood, pages so far merged) for its node. */
  show(nb, { message = null } = {}) {
    this.handle = nb.node.handle;
    this.page = nb;
    this.root.hidden = false;
    this.root.replaceChildren(...this._render(nb), message ? this._msg(message.text, message.kind) : "");
  }

  setMessage(text, kind = "ok") {
    this.root.querySelectorAll(".msg.panel-msg").forEach((el) => el.remove());
    const m = this._msg(text, kind);
    const anchor = this.root.querySelector(".node-actions");
    if (anchor) anchor.after(m);
    else this.root.append(m);
  }

  _msg(text, kind) {
    return h(`div.msg.panel-msg.${kind}`, { role: kind === "err" ? "alert" : "status", text });
  }

  _render(nb) {
    const n = nb.node;
    const app = this.app;
    const out = [];
    out.push(h("h2", { id: "node-name", text: n.name ?? n.handle }));
    out.push(h("div.handle.mono", { id: "node-handle", text: n.handle }));
    out.push(h("dl", {},
      h("dt", { text: "type" }), h("dd", { id: "node-type", text: n.type ?? "–" }),
      h("dt", { text: "belief" }), h("dd", { id: "node-belief" }, beliefBar(n.belief)),
      h("dt", { text: "feedback" }),
      h("dd", { text: `${n.approvals ?? 0} approved · ${n.disapprovals ?? 0} disapproved` }),
      n.id ? [h("dt", { text: "id" }), h("dd.mono", { text: n.id })] : null,
    ));
    out.push(h("div.actions.node-actions", {},
      h("button.approve", { type: "button", id: "node-approve", title: "This node is right",
        onclick: () => app.feedback({ handle: n.handle }, "approve") }, "✓ Approve"),
      h("button.disapprove", { type: "button", id: "node-disapprove", title: "This node is wrong",
        onclick: () => app.feedback({ handle: n.handle }, "disapprove") }, "✗ Disapprove"),
      app.view.mode === "overview"
        ? h("button", { type: "button", id: "explore-here", onclick: () => app.exploreFrom(n.handle) }, "Explore from here")
        : h("button", { type: "button", id: "node-expand", onclick: () => app.expand(n.handle) }, "Expand"),
    ));

    const props = Object.entries(n.props || {});
    if (props.length) {
      out.push(h("h3", { text: "Properties" }));
      out.push(h("table.props", {}, props.map(([k, v]) => h("tr", {},
        h("td.muted", { text: k }),
        h("td.mono", { text: typeof v === "string" ? v : JSON.stringify(v) })))));
    }

    const media = n.media || [];
    if (media.length) {
      out.push(h("h3", { text: `Media (${media.length})` }));
      out.push(h("div.thumbs", {}, media.map((m) => {
        const url = api.mediaUrl(m);
        return h("a", { href: url, target: "_blank", rel: "noopener", title: String(m.key || m) },
          h("img", { src: thumbnailUrl(m, url), alt: "media", loading: "lazy",
            onerror: (ev) => { ev.target.replaceWith(h("span.muted.mono", { text: "file" })); } }));
      })));
    }

    const shape = shapePreview(n, nb.edges || []);
    if (shape) out.push(h("h3", { text: "3D shape" }), shape);

    const sources = n.sources || [];
    out.push(h("h3", { text: `Provenance (${sources.length} feed${sources.length === 1 ? "" : "s"})` }));
    out.push(sources.length
      ? h("ol.sources", {}, sources.map((s) => {
        const id = typeof s === "string" ? s : s.id;
        const ev = (nb.evidence || {})[id];
        const src = (typeof s === "object" && s.source) || (ev && ev.source);
        const label = src ? `${src} · ${id.slice(0, 12)}` : id;
        return h("li", {}, h("a.mono.feed-link", { href: api.feedUrl(id), target: "_blank", rel: "noopener", text: label }),
          ...this._evidenceBits(ev));
      }))
      : h("div.muted", { text: "no source feeds recorded" }));

    out.push(...this._renderEdges(nb));
    out.push(...this._renderAddEdge(n));
    return out;
  }

  /** Where a document's assertion comes from: its back pointer (http(s) only) and keywords. */
  _evidenceBits(ev) {
    if (!ev) return [];
    const bits = [];
    const link = ev.source_url ? api.safeLink(ev.source_url) : null;
    if (link) bits.push(" ", h("a.source-url", { href: link, target: "_blank", rel: "noopener noreferrer", text: "source" }));
    else if (ev.source_url) bits.push(" ", h("span.muted", { text: ev.source_url }));
    if (ev.keywords && ev.keywords.length) bits.push(" ", h("span.keywords", { text: ev.keywords.join(", ") }));
    return bits;
  }

  /** The evidence of one edge: a line per source document that asserted it. */
  _edgeEvidence(e, evidence) {
    const docs = (e.sources || []).filter((id) => evidence[id]);
    if (!docs.length) return "";
    // divs, not a nested list: "#edge-list li" stays one row per edge
    return h("div.evidence", {}, docs.map((id) => {
      const ev = evidence[id];
      return h("div", {}, h("a.mono.evidence-link", { href: api.feedUrl(id), target: "_blank", rel: "noopener",
        text: `${ev.source || "?"} · ${id.slice(0, 12)}` }), ...this._evidenceBits(ev));
    }));
  }

  _renderEdges(nb) {
    const n = nb.node;
    const out = [];
    out.push(h("h3", { text: `Edges (${nb.total ?? nb.edges.length})` }));
    const counts = Object.entries(nb.counts || {});
    if (counts.length) {
      out.push(h("div.chips", {}, counts.map(([t, c]) => {
        const num = typeof c === "number" ? c : (c.total ?? (c.out || 0) + (c.in || 0));
        return h(`span.chip${this.app.typeFilter === t ? ".on" : ""}`, {
          title: `show only ${t}`, onclick: () => this.app.filterEdges(this.app.typeFilter === t ? null : t),
        }, `${t} ${num}`);
      })));
    }
    const list = h("ul.edges", { id: "edge-list" });
    for (const e of nb.edges) {
      const out_ = e.src === n.handle;
      const other = out_ ? e.dst : e.src;
      const otherNode = nb.neighbors[other];
      const otherLabel = otherNode && otherNode.name && otherNode.name !== other ? `${otherNode.name} (${other})` : other;
      const li = h("li", { dataset: { src: e.src, type: e.type, dst: e.dst } },
        h("div.what", {},
          h("span.etype", { text: out_ ? `${e.type} →` : `← ${e.type}` }), " ",
          h("a.mono", { href: "#", onclick: (ev) => { ev.preventDefault(); this.app.openNode(other, { expand: false }); } }, otherLabel)),
        h("div.btns", {},
          h("button.approve", { type: "button", title: "approve this edge",
            onclick: () => this.app.feedback({ src: e.src, type: e.type, dst: e.dst }, "approve") }, "✓"),
          h("button.disapprove", { type: "button", title: "disapprove this edge",
            onclick: () => this.app.feedback({ src: e.src, type: e.type, dst: e.dst }, "disapprove") }, "✗"),
          h("button.delete", { type: "button", title: "delete this edge (click twice)",
            onclick: (ev) => this._confirmDelete(ev.currentTarget, e) }, "del")),
        h("div.meta", {}, "belief ", h("span.edge-belief", { text: fmtBelief(e.belief) }),
          e.sources ? ` · ${e.sources.length} source${e.sources.length === 1 ? "" : "s"}` : "",
          e.approvals || e.disapprovals ? ` · ${e.approvals || 0}✓ ${e.disapprovals || 0}✗` : ""),
        this._edgeEvidence(e, nb.evidence || {}));
      if (this.app.view.highlightEdges.has(`${e.src}\u0001${e.type}\u0001${e.dst}`)) li.classList.add("hl");
      list.append(li);
    }
    out.push(list);
    if (nb.nextOffset !== null && nb.nextOffset !== undefined) {
      const left = Math.max(0, (nb.total ?? 0) - nb.edges.length);
      out.push(h("button", { type: "button", id: "show-more", onclick: () => this.app.showMore(n.handle) },
        `Show more${left ? ` (${left} left)` : ""}`));
    } else if (!nb.edges.length) {
      out.push(h("div.muted", { text: "no edges" }));
    }
    return out;
  }

  _confirmDelete(btn, e) {
    if (btn.dataset.armed) {
      this.app.deleteEdge(e);
      return;
    }
    btn.dataset.armed = "1";
    btn.textContent = "delete?";
    setTimeout(() => {
      if (btn.isConnected) {
        delete btn.dataset.armed;
        btn.textContent = "del";
      }
    }, 3000);
  }

  _renderAddEdge(n) {
    const types = this.app.edgeTypes;
    const typeSel = h("select", { name: "type", id: "add-edge-type", "aria-label": "edge type" },
      types.map((t) => h("option", { value: t.name, title: t.description || "" }, t.name)));
    const dirSel = h("select", { name: "dir", id: "add-edge-dir", "aria-label": "direction" },
      h("option", { value: "out" }, `${n.handle} → other`), h("option", { value: "in" }, `other → ${n.handle}`));
    const listId = "add-edge-suggest";
    const other = h("input", { name: "other", id: "add-edge-other", list: listId, placeholder: "other node's handle",
      autocomplete: "off", required: true });
    const dl = h("datalist", { id: listId });
    other.addEventListener("input", debounce(async () => {
      const q = other.value.trim();
      if (q.length < 2) return;
      try {
        const hits = await api.search(q, 8);
        dl.replaceChildren(...hits.map((x) => h("option", { value: x.handle }, x.name || x.handle)));
      } catch { /* suggestions are optional */ }
    }, 200));
    const form = h("form.add-edge", { id: "add-edge", onsubmit: (ev) => {
      ev.preventDefault();
      const o = other.value.trim();
      if (!o) return;
      const edge = dirSel.value === "out" ? { src: n.handle, type: typeSel.value, dst: o } : { src: o, type: typeSel.value, dst: n.handle };
      this.app.addEdge(edge);
    } },
    h("label", { for: "add-edge-type", text: "type" }), typeSel,
    h("label", { for: "add-edge-dir", text: "direction" }), dirSel,
    h("label", { for: "add-edge-other", text: "node" }), other, dl,
    h("button.primary", { type: "submit", id: "add-edge-submit" }, "Add edge"));
    return [h("h3", { text: "Add an edge" }), form];
  }
}
