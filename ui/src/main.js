// The RoboBrain visualizer: search, neighborhood explorer, node panel with feedback and
// edits, RQL console, and the whole-graph overview. Served by the API at /ui/.

import * as api from "./api.js";
import { debounce, fmtBelief, h } from "./dom.js";
import { WorkList } from "./gaps.js";
import { LabellingPage } from "./labelling.js";
import { edgeKey, GraphView, typeColor } from "./graphview.js";
import { NodePanel } from "./panel.js";
import { RqlConsole } from "./rqlconsole.js";

const FANOUT = 25; // neighbors added per expansion; "show more" adds the next page

class App {
  constructor() {
    this.statusEl = document.getElementById("status");
    this.view = new GraphView(document.getElementById("graph"), {
      onNodeClick: (handle, mode) => this.onNodeClick(handle, mode),
      onStageClick: () => {},
    });
    this.panel = new NodePanel(document.getElementById("panel"), this);
    this.console = new RqlConsole(this);
    this.worklist = new WorkList(this); // held feeds and unanswered questions
    this.labelling = new LabellingPage(this); // PlanIt trajectory labels (docs/planit.md)
    this.pages = new Map(); // handle -> neighborhood loaded so far
    this.expanded = new Set();
    this.edgeTypes = [];
    this.typeFilter = null;
    this.busy = 0;
    this._wireSearch();
    this._wireToolbar();
    new ResizeObserver(() => this.view.sigma.resize()).observe(document.getElementById("stage"));
  }

  async init() {
    try {
      const t = await api.graphTypes();
      this.edgeTypes = t.edge_types || [];
    } catch (e) {
      this.setStatus(`could not load edge types: ${e.message}`);
    }
    this.refreshStats();
    const hash = decodeURIComponent(location.hash.slice(1));
    if (hash && hash !== "label") this.openNode(hash, { expand: true }); // #label: the Label page
  }

  async refreshStats() {
    try {
      const s = await api.stats();
      const n = s.nodes ?? s.node_count ?? (s.graph && s.graph.nodes);
      const e = s.edges ?? s.edge_count ?? (s.graph && s.graph.edges);
      const fmt = (v) => (typeof v === "number" ? v.toLocaleString("en") : typeof v === "object" && v ? (v.total ?? "?").toLocaleString("en") : "?");
      document.getElementById("stats").textContent = `${fmt(n)} nodes · ${fmt(e)} edges`;
    } catch { /* stats are decoration */ }
  }

  setStatus(text) {
    this.statusEl.textContent = text;
  }

  async _task(label, fn) {
    this.busy += 1;
    document.body.dataset.busy = String(this.busy);
    this.setStatus(label);
    try {
      return await fn();
    } catch (e) {
      this.setStatus(`${label.replace(/…$/, "")} failed: ${e.message}`);
      if (this.panel.handle) this.panel.setMessage(e.message, "err");
      console.error(e);
      return undefined;
    } finally {
      this.busy -= 1;
      document.body.dataset.busy = String(this.busy);
      if (!this.busy && this.statusEl.textContent === label) this.setStatus("");
    }
  }

  _hideEmpty() {
    document.getElementById("empty").hidden = true;
  }

  _legend() {
    const g = this.view.graph;
    const types = new Set();
    g.forEachNode((_, a) => types.add(a.kind));
    document.getElementById("legend").replaceChildren(...[...types].sort().slice(0, 14)
      .map((t) => h("span", { style: `--c:${typeColor(t)}`, text: t })));
  }

  // -- search -----------------------------------------------------------------------------
  _wireSearch() {
    const input = document.getElementById("search");
    const list = document.getElementById("search-results");
    let hits = [];
    let active = -1;
    let ctrl = null;
    const render = () => {
      list.replaceChildren(...hits.map((x, i) => h("li", {
        role: "option", "aria-selected": String(i === active), dataset: { handle: x.handle },
        onmousedown: (ev) => { ev.preventDefault(); choose(i); },
      }, h("span", { text: x.name || x.handle }), h("span.h.mono", { text: x.handle }),
      h("span.h", { text: `${x.type || ""} · ${fmtBelief(x.belief)}` }))));
      list.hidden = !hits.length;
    };
    const choose = (i) => {
      const hit = hits[i];
      if (!hit) return;
      list.hidden = true;
      input.blur();
      this.openNode(hit.handle, { expand: false, node: hit });
    };
    const run = debounce(async () => {
      const q = input.value.trim();
      if (!q) { hits = []; render(); return; }
      if (ctrl) ctrl.abort();
      ctrl = new AbortController();
      try {
        hits = await api.search(q, 12, { signal: ctrl.signal });
        active = hits.length ? 0 : -1;
        render();
        list.dataset.query = q;
      } catch (e) {
        if (e.name !== "AbortError") this.setStatus(`search failed: ${e.message}`);
      }
    }, 120);
    input.addEventListener("input", run);
    input.addEventListener("focus", () => { if (hits.length) list.hidden = false; });
    input.addEventListener("blur", () => setTimeout(() => { list.hidden = true; }, 150));
    input.addEventListener("keydown", (ev) => {
      if (ev.key === "ArrowDown") { active = Math.min(hits.length - 1, active + 1); render(); ev.preventDefault(); }
      else if (ev.key === "ArrowUp") { active = Math.max(0, active - 1); render(); ev.preventDefault(); }
      else if (ev.key === "Enter") { if (active >= 0) choose(active); ev.preventDefault(); }
      else if (ev.key === "Escape") { list.hidden = true; }
    });
  }

  _wireToolbar() {
    const ex = document.getElementById("mode-explore");
    const ov = document.getElementById("mode-overview");
    ex.addEventListener("click", () => this.setMode("explore"));
    ov.addEventListener("click", () => this.setMode("overview"));
    document.getElementById("fit").addEventListener("click", () => this.view.fit());
    document.getElementById("clear").addEventListener("click", () => {
      this.view.clearExplore();
      this.pages.clear();
      this.expanded.clear();
      this.panel.hide();
      this.view.refresh();
      this.view.sigma.resize();
      document.getElementById("empty").hidden = this.view.mode !== "explore";
    });
    document.getElementById("key-button").addEventListener("click", async () => {
      const k = prompt("API key for feedback and edits (empty to sign out):", "");
      if (k === null) return;
      try {
        const s = await api.login(k.trim());
        this.setStatus(s.authenticated ? `signed in: ${s.role}` : `signed out: ${s.role}`);
      } catch (e) {
        this.setStatus(`sign-in failed: ${e.message}`);
      }
    });
    api.migrateStoredKey();
  }

  async setMode(mode) {
    document.getElementById("mode-explore").classList.toggle("on", mode === "explore");
    document.getElementById("mode-overview").classList.toggle("on", mode === "overview");
    if (mode === "explore") {
      this.view.useExplore();
      document.getElementById("empty").hidden = this.view.explore.order > 0;
      this._legend();
      return;
    }
    this._hideEmpty();
    if (!this.view.overviewGraph) {
      const data = await this._task("loading the whole-graph overview…", () => api.overview());
      if (!data) return;
      const t0 = performance.now();
      this.view.loadOverview(data);
      this.overviewInfo = data;
      const ms = Math.round(performance.now() - t0);
      const cut = data.truncated ? ` of ${data.total_nodes.toLocaleString("en")} / ${data.total_edges.toLocaleString("en")}` : "";
      this.overviewStatus = `overview: ${data.nodes.handle.length.toLocaleString("en")} nodes, ` +
        `${data.edges.src.length.toLocaleString("en")} edges${cut} · layout ${data.layout.seconds}s on the server, ` +
        `graph built in ${ms} ms`;
    }
    this.view.useOverview();
    this.setStatus(this.overviewStatus);
    this._legend();
    document.body.dataset.overview = "ready";
  }

  // -- nodes and neighborhoods ----------------------------------------------------------
  onNodeClick(handle, mode) {
    if (mode === "overview") {
      this.view.select(handle);
      this.openNode(handle, { expand: false, keepMode: true });
      return;
    }
    this.openNode(handle, { expand: !this.expanded.has(handle) });
  }

  /** Show a node in the panel (adding it to the explore graph); optionally expand it. */
  async openNode(handle, { expand = false, node = null, keepMode = false } = {}) {
    if (!keepMode && this.view.mode !== "explore") await this.setMode("explore");
    this._hideEmpty();
    this.typeFilter = null;
    return this._task(`loading ${handle}…`, async () => {
      const nb = await api.node(handle, { limit: FANOUT, offset: 0 });
      this.pages.set(handle, nb);
      if (this.view.mode === "explore") {
        this.view.upsertNode(node ? { ...node, ...nb.node } : nb.node);
        if (expand) this._addNeighbors(handle, nb);
        else this._linkKnown(nb);
        this.view.select(handle);
        this.view.refresh();
        this._legend();
        if (expand || this.view.explore.order === 1) this.view.focusOn([handle, ...nb.edges.map((e) => (e.src === handle ? e.dst : e.src))]);
      }
      this.panel.show(nb);
      location.hash = encodeURIComponent(handle);
      document.body.dataset.selected = handle;
    });
  }

  async expand(handle) {
    if (this.view.mode !== "explore") await this.setMode("explore");
    let nb = this.pages.get(handle);
    if (!nb) {
      await this.openNode(handle, { expand: true });
      return;
    }
    this._addNeighbors(handle, nb);
    this.view.refresh();
    this._legend();
  }

  exploreFrom(handle) {
    this.setMode("explore").then(() => this.openNode(handle, { expand: true }));
  }

  _neighborOf(handle, e) {
    return e.src === handle ? e.dst : e.src;
  }

  _addNeighbors(handle, nb, edges = nb.edges) {
    const fresh = [];
    for (const e of edges) {
      const other = this._neighborOf(handle, e);
      const n = nb.neighbors[other] || { handle: other, name: other, type: "Concept", belief: 0.5 };
      if (this.view.upsertNode(n, { near: handle })) fresh.push(other);
    }
    for (const e of edges) this.view.upsertEdge(e);
    this.view.placeAround(handle, fresh);
    this.expanded.add(handle);
    this.view.explore.setNodeAttribute(handle, "expanded", true);
    document.body.dataset.expanded = [...this.expanded].join(" ");
  }

  _linkKnown(nb) {
    // edges of this node whose other end is already drawn
    for (const e of nb.edges) this.view.upsertEdge(e);
  }

  async showMore(handle) {
    const nb = this.pages.get(handle);
    if (!nb || nb.nextOffset === null) return;
    await this._task(`loading more of ${handle}…`, async () => {
      const more = await api.node(handle, { limit: FANOUT, offset: nb.nextOffset, type: this.typeFilter });
      const merged = { ...more, edges: [...nb.edges, ...more.edges], neighbors: { ...nb.neighbors, ...more.neighbors },
        evidence: { ...(nb.evidence || {}), ...(more.evidence || {}) } };
      this.pages.set(handle, merged);
      if (this.view.mode === "explore") {
        this._addNeighbors(handle, merged, more.edges);
        this.view.refresh();
      }
      this.panel.show(merged);
    });
  }

  async filterEdges(type) {
    const handle = this.panel.handle;
    if (!handle) return;
    this.typeFilter = type;
    await this._task(`loading ${type || "all"} edges…`, async () => {
      const nb = await api.node(handle, { limit: FANOUT, offset: 0, type });
      this.pages.set(handle, nb);
      if (this.view.mode === "explore") {
        this._addNeighbors(handle, nb);
        this.view.refresh();
      }
      this.panel.show(nb);
    });
  }

  /** Reload the shown node's loaded edges (after feedback or an edit) in one request. */
  async _reloadShown() {
    const handle = this.panel.handle;
    if (!handle) return null;
    const old = this.pages.get(handle);
    // one more than was shown, so an edge just added shows up even after "show more"
    const limit = Math.min(500, Math.max(FANOUT, old ? old.edges.length + 1 : 0));
    const nb = await api.node(handle, { limit, offset: 0, type: this.typeFilter });
    this.pages.set(handle, nb);
    if (this.view.mode === "explore") {
      this.view.upsertNode(nb.node);
      for (const e of nb.edges) this.view.upsertEdge(e);
      this.view.refresh();
    }
    return nb;
  }

  // -- feedback and edits -----------------------------------------------------------------
  async feedback(target, verdict) {
    const isEdge = "src" in target;
    const before = this._beliefOf(target);
    await this._task(`${verdict === "approve" ? "approving" : "disapproving"}…`, async () => {
      await api.feedback(target, verdict);
      const nb = await this._reloadShown();
      if (!nb) return;
      const after = isEdge
        ? (nb.edges.find((e) => e.src === target.src && e.type === target.type && e.dst === target.dst) || {}).belief
        : (nb.node.handle === target.handle ? nb.node.belief : undefined);
      const what = isEdge ? `${target.src} -${target.type}-> ${target.dst}` : target.handle;
      this.panel.show(nb, { message: { text: `${verdict}d ${what}: belief ${fmtBelief(before)} → ${fmtBelief(after)}`, kind: "ok" } });
      this.refreshStats();
    });
  }

  _beliefOf(target) {
    const nb = this.pages.get(this.panel.handle);
    if (!nb) return undefined;
    if ("src" in target) {
      const e = nb.edges.find((x) => x.src === target.src && x.type === target.type && x.dst === target.dst);
      return e && e.belief;
    }
    return nb.node.handle === target.handle ? nb.node.belief : undefined;
  }

  async addEdge(edge) {
    await this._task("adding edge…", async () => {
      await api.addEdge(edge);
      const nb = await this._reloadShown();
      const center = this.panel.handle;
      const other = edge.src === center ? edge.dst : edge.src;
      if (this.view.mode === "explore" && !this.view.hasNode(other)) {
        const found = nb && nb.neighbors[other];
        this.view.upsertNode(found || { handle: other, name: other }, { near: center });
        this.view.placeAround(center, [other]);
      }
      this.view.upsertEdge({ ...edge, belief: (nb && (nb.edges.find((e) => edgeKey(e) === edgeKey(edge)) || {}).belief) ?? 0.5 });
      this.view.refresh();
      if (nb) this.panel.show(nb, { message: { text: `added ${edge.src} -${edge.type}-> ${edge.dst}`, kind: "ok" } });
      this.refreshStats();
      this.worklist.edited();
    });
  }

  async deleteEdge(edge) {
    await this._task("deleting edge…", async () => {
      await api.deleteEdge(edge);
      this.view.removeEdge(edge);
      this.view.refresh();
      const nb = await this._reloadShown();
      if (nb) this.panel.show(nb, { message: { text: `deleted ${edge.src} -${edge.type}-> ${edge.dst}`, kind: "ok" } });
      this.refreshStats();
    });
  }

  // -- RQL results ------------------------------------------------------------------------
  /** Highlight an answer's nodes and edges; in explore mode, draw the ones not shown yet. */
  async highlightResult(nodes, edges) {
    const handles = [...nodes.keys()];
    for (const e of edges.values()) { handles.push(e.src, e.dst); }
    if (this.view.mode === "explore") {
      this._hideEmpty();
      const missing = handles.filter((x) => !this.view.hasNode(x));
      const fresh = [];
      for (const x of new Set(missing)) {
        const n = nodes.get(x) || { handle: x, name: x };
        if (this.view.upsertNode(n)) fresh.push(x);
      }
      if (fresh.length) {
        // answer nodes that were not drawn yet go on a ring around what they connect to
        const anchor = handles.find((x) => !fresh.includes(x)) || fresh[0];
        this.view.placeAround(anchor, fresh.filter((x) => x !== anchor));
      }
      for (const e of edges.values()) this.view.upsertEdge(e);
      this._legend();
    }
    const keys = [...edges.keys()];
    // edges between answer nodes that the graph shows count as part of the answer too
    this.view.setHighlight(handles, keys);
    if (handles.length) {
      // frame the answer with what it hangs on: its drawn neighbors
      const g = this.view.graph;
      const around = new Set(handles);
      for (const x of handles) {
        if (around.size > 400) break;
        if (g.hasNode(x)) g.forEachNeighbor(x, (nb) => around.add(nb));
      }
      this.view.focusOn([...around]);
    }
    document.body.dataset.highlighted = [...new Set(handles)].sort().join(" ");
  }
}

function start() {
  const app = new App();
  window.robobrain = {
    app,
    mode: () => app.view.mode,
    highlighted: () => [...app.view.highlight].sort(),
    hasNode: (handle) => app.view.graph && app.view.graph.hasNode(handle),
    nodeDisplay: (handle) => {
      const g = app.view.graph;
      if (!g || !g.hasNode(handle)) return null;
      return app.view.sigma.getNodeDisplayData(handle) || null;
    },
    screenPosition: (handle) => app.view.screenPosition(handle),
    graphSize: () => ({ nodes: app.view.graph.order, edges: app.view.graph.size }),
    busy: () => app.busy,
    /** Milliseconds to draw one frame of the current view (refresh + two animation frames). */
    frameMs: () => new Promise((resolve) => {
      const t0 = performance.now();
      app.view.sigma.refresh();
      requestAnimationFrame(() => requestAnimationFrame(() => resolve(performance.now() - t0)));
    }),
  };
  app.init().then(() => { document.body.dataset.ready = "1"; });
}

if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
else start();
