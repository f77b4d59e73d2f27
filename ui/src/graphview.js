// The WebGL graph: sigma.js drawing a graphology graph, in two modes.
// - explore: the neighborhoods the user opened, placed around the node that was expanded;
// - overview: the whole graph (bounded by the server), positions from the server's layout.
// Highlights (RQL results, the selection) are applied in the reducers, never by rewriting
// attributes, so clearing them is free even on 50K nodes.

import Graph from "graphology";
import Sigma from "sigma";
import { EdgeLineProgram, NodePointProgram, drawDiscNodeLabel } from "sigma/rendering";

const PALETTE = ["#4e79a7", "#f28e2b", "#59a14f", "#b07aa1", "#76b7b2", "#edc948",
  "#ff9da7", "#9c755f", "#bab0ac", "#e15759", "#86bcb6", "#8cd17d", "#a0cbe8", "#d4a6c8"];
const KNOWN = { Concept: 0, Word: 1, Image: 2, Media: 2, PointCloud: 3, Heatmap: 4,
  Parameters: 5, Trajectory: 6, DeepFeature: 7, Activity: 8, Object: 10, Attribute: 11,
  Affordance: 12, Human: 13 };
export const HIGHLIGHT = "#e8175d";
const DIM_NODE = "#d9dde3";
const DIM_EDGE = "#eceef1";
// media nodes drawn as their picture: sigma 3.0 bundles no image program, so the thumbnail is
// painted on the label layer (a 2D canvas above the WebGL nodes), over the node's disc
const IMAGE_TYPES = new Set(["Image", "Heatmap", "Media"]);
const DRAWN_PX = 48; // thumbnail fetched for drawing on the graph
const HOVER_PX = 96; // thumbnail in the hover tooltip (the node panel's size: one cache entry)

export function thumbnailUrl(key, size) {
  return `/media/${encodeURIComponent(key)}/thumbnail?size=${size}`;
}

export function typeColor(type) {
  if (type in KNOWN) return PALETTE[KNOWN[type]];
  let h = 0;
  for (const c of String(type)) h = (h * 31 + c.charCodeAt(0)) >>> 0;
  return PALETTE[h % PALETTE.length];
}

export function edgeKey(e) {
  return `${e.src}\u0001${e.type}\u0001${e.dst}`;
}

function beliefSize(b) {
  return 1 + 2.5 * Math.max(0, Math.min(1, b ?? 0.5));
}

function beliefEdgeColor(b) {
  // low belief: light grey; high belief: dark slate
  const v = Math.round(200 - 130 * Math.max(0, Math.min(1, b ?? 0.5)));
  return `rgb(${v},${v + 8},${v + 18})`;
}

export class GraphView {
  constructor(container, { onNodeClick, onStageClick } = {}) {
    this.container = container;
    this.explore = new Graph({ multi: true, type: "directed" });
    this.overviewGraph = null;
    this.mode = "explore";
    this.highlight = new Set(); // node handles
    this.highlightEdges = new Set(); // edge keys
    this.selected = null;
    this.sigma = new Sigma(this.explore, container, {
      allowInvalidContainer: true,
      defaultEdgeType: "arrow",
      renderEdgeLabels: true,
      edgeLabelSize: 11,
      edgeLabelColor: { color: "#8593a3" },
      labelRenderedSizeThreshold: 6,
      labelDensity: 0.7,
      zIndex: true,
      minCameraRatio: 0.01,
      maxCameraRatio: 20,
      // the overview draws points and 1px lines: the cheapest programs, for 50K / 100K
      nodeProgramClasses: { point: NodePointProgram },
      edgeProgramClasses: { thin: EdgeLineProgram },
      nodeReducer: (node, data) => this._nodeReducer(node, data),
      edgeReducer: (edge, data) => this._edgeReducer(edge, data),
      defaultDrawNodeLabel: (ctx, data, settings) => this._drawLabel(ctx, data, settings),
    });
    this.images = new Map(); // media key -> HTMLImageElement (loaded or loading)
    this.drawn = new Set(); // media keys drawn as pictures so far
    this.sigma.on("clickNode", ({ node }) => onNodeClick && onNodeClick(node, this.mode));
    this.sigma.on("clickStage", () => onStageClick && onStageClick());
    // hover labels: sigma draws them itself on its hover layer (no refresh of the graph);
    // a node with media also shows its first medium's thumbnail in a tooltip
    this.tooltip = document.createElement("div");
    this.tooltip.id = "graph-thumb";
    this.tooltip.hidden = true;
    this.tooltip.style.cssText = "position:absolute;z-index:10;pointer-events:none;"
      + "background:#fff;border:1px solid #c3c9d2;border-radius:4px;padding:3px;"
      + "box-shadow:0 2px 8px rgba(0,0,0,.2)";
    container.append(this.tooltip);
    this.sigma.on("enterNode", ({ node }) => this._showThumb(node));
    this.sigma.on("leaveNode", () => this._hideThumb());
  }

  _showThumb(node) {
    const g = this.graph;
    const key = g && g.hasNode(node) ? g.getNodeAttribute(node, "thumb") : null;
    if (!key) return;
    const img = document.createElement("img");
    img.alt = "thumbnail";
    img.src = thumbnailUrl(key, HOVER_PX);
    img.style.display = "block";
    img.onerror = () => this._hideThumb(); // not an image (415): no tooltip
    const pos = this.sigma.graphToViewport(g.getNodeAttributes(node));
    this.tooltip.dataset.node = node;
    // beside the node, flipped to the other side where it would leave the graph's box
    const box = HOVER_PX + 8, gap = 14;
    const { clientWidth: w, clientHeight: h } = this.container;
    const left = pos.x + gap + box > w ? pos.x - gap - box : pos.x + gap;
    const top = pos.y + gap + box > h ? pos.y - gap - box : pos.y + gap;
    this.tooltip.style.left = `${Math.round(Math.max(0, left))}px`;
    this.tooltip.style.top = `${Math.round(Math.max(0, top))}px`;
    this.tooltip.replaceChildren(img);
    this.tooltip.hidden = false;
  }

  _hideThumb() {
    this.tooltip.hidden = true;
    delete this.tooltip.dataset.node;
    this.tooltip.replaceChildren();
  }

  /** The loaded picture of a media key, or null (loading starts; a redraw follows). */
  _image(key) {
    let img = this.images.get(key);
    if (!img) {
      img = new Image();
      img.onload = () => this.sigma.scheduleRender();
      img.onerror = () => { img.failed = true; };
      img.src = thumbnailUrl(key, DRAWN_PX);
      this.images.set(key, img);
    }
    return img.complete && !img.failed && img.naturalWidth ? img : null;
  }

  _drawLabel(ctx, data, settings) {
    const img = data.picture ? this._image(data.picture) : null;
    if (img) {
      const side = Math.max(2 * data.size, 22);
      const w = img.naturalWidth >= img.naturalHeight ? side
        : side * img.naturalWidth / img.naturalHeight;
      const h = w === side ? side * img.naturalHeight / img.naturalWidth : side;
      ctx.fillStyle = "#fff";
      ctx.fillRect(data.x - w / 2 - 1, data.y - h / 2 - 1, w + 2, h + 2);
      ctx.drawImage(img, data.x - w / 2, data.y - h / 2, w, h);
      ctx.strokeStyle = data.color;
      ctx.lineWidth = 1.5;
      ctx.strokeRect(data.x - w / 2 - 1, data.y - h / 2 - 1, w + 2, h + 2);
      this.drawn.add(data.picture);
      this.container.dataset.pictures = String(this.drawn.size); // for tests and benches
      drawDiscNodeLabel(ctx, { ...data, size: w / 2 }, settings);
      return;
    }
    drawDiscNodeLabel(ctx, data, settings);
  }

  get graph() {
    return this.mode === "overview" ? this.overviewGraph : this.explore;
  }

  _focusSet() {
    // what stays bright: highlights if any, else nothing is dimmed
    return this.highlight.size ? this.highlight : null;
  }

  // Sigma hands the reducers its own shallow copy of the attributes, so they change it in
  // place: no allocation per item, which matters at 150K items per refresh.
  _nodeReducer(node, data) {
    const focus = this._focusSet();
    if (focus && focus.has(node)) {
      data.color = HIGHLIGHT;
      data.size = Math.max(data.size * 1.6, 7);
      data.zIndex = 2;
      data.forceLabel = true;
      data.highlighted = true;
    } else if (focus) {
      data.color = DIM_NODE;
      data.zIndex = 0;
      if (this.mode === "overview") data.label = "";
    }
    if (node === this.selected) {
      data.highlighted = true;
      data.forceLabel = true;
      data.zIndex = 3;
      data.size = Math.max(data.size, 9);
    }
    // a media node is drawn as its picture on the label layer: its "label" is always drawn
    if (this.mode === "explore" && data.picture && data.color !== DIM_NODE) data.forceLabel = true;
    return data;
  }

  _edgeReducer(edge, data) {
    if (this.highlightEdges.size && this.highlightEdges.has(edge)) {
      data.color = HIGHLIGHT;
      data.size = Math.max(data.size * 1.5, 2.5);
      data.zIndex = 2;
      return data;
    }
    const focus = this._focusSet();
    const selected = this.mode === "explore" ? this.selected : null;
    if (!focus && !selected) return data;
    const g = this.graph;
    const s = g.source(edge), t = g.target(edge);
    if (focus) data.color = focus.has(s) && focus.has(t) ? HIGHLIGHT : DIM_EDGE;
    if (selected && (s === selected || t === selected)) data.zIndex = 1;
    return data;
  }

  refresh() {
    this.sigma.refresh();
  }

  // -- explore mode ---------------------------------------------------------------------
  useExplore() {
    if (this.mode !== "explore") {
      this.mode = "explore";
      this.sigma.setGraph(this.explore);
      this.sigma.setSettings({ defaultEdgeType: "arrow", defaultNodeType: "circle",
        renderEdgeLabels: true, labelRenderedSizeThreshold: 6, hideEdgesOnMove: false });
    }
  }

  hasNode(handle) {
    return this.explore.hasNode(handle);
  }

  /** Add or update a node of the explore graph; new nodes go near `near` (a handle). */
  upsertNode(n, { near = null, x = null, y = null } = {}) {
    const g = this.explore;
    const attrs = {
      label: n.name && n.name !== n.handle ? `${n.name} (${n.handle})` : n.handle,
      name: n.name ?? n.handle,
      kind: n.type, // not "type": sigma reads "type" as the name of a node program
      belief: n.belief,
      size: 4 + 5 * (n.belief ?? 0.5),
      color: typeColor(n.type),
    };
    const first = (n.media || [])[0];
    const key = typeof first === "string" ? first : first && first.key;
    if (key) {
      attrs.thumb = key; // the hover tooltip's thumbnail (hidden again if not an image)
      if (IMAGE_TYPES.has(n.type)) attrs.picture = key; // drawn as the image itself
    }
    if (g.hasNode(n.handle)) {
      g.mergeNodeAttributes(n.handle, attrs);
      return false;
    }
    let px = x, py = y;
    if (px === null || py === null) {
      if (near && g.hasNode(near)) {
        const a = Math.random() * Math.PI * 2;
        px = g.getNodeAttribute(near, "x") + 2 * Math.cos(a);
        py = g.getNodeAttribute(near, "y") + 2 * Math.sin(a);
      } else {
        const k = g.order;
        const a = k * 2.399963;
        const r = 3 * Math.sqrt(k);
        px = r * Math.cos(a);
        py = r * Math.sin(a);
      }
    }
    g.addNode(n.handle, { ...attrs, x: px, y: py, expanded: false });
    return true;
  }

  upsertEdge(e) {
    const g = this.explore;
    if (!g.hasNode(e.src) || !g.hasNode(e.dst)) return false;
    const key = edgeKey(e);
    const attrs = { etype: e.type, belief: e.belief, size: beliefSize(e.belief),
      label: `${e.type} ${(e.belief ?? 0.5).toFixed(2)}`,
      color: beliefEdgeColor(e.belief) };
    if (g.hasEdge(key)) g.mergeEdgeAttributes(key, attrs);
    else g.addDirectedEdgeWithKey(key, e.src, e.dst, attrs);
    return true;
  }

  removeEdge(e) {
    const key = edgeKey(e);
    if (this.explore.hasEdge(key)) this.explore.dropEdge(key);
    if (this.overviewGraph && this.overviewGraph.hasEdge(key)) this.overviewGraph.dropEdge(key);
  }

  /**
   * Place the not-yet-placed neighbors of `center` on rings around it, opening away from
   * where the center itself hangs (so repeated expansions grow outward like a tree).
   */
  placeAround(center, handles) {
    const g = this.explore;
    if (!handles.length || !g.hasNode(center)) return;
    const cx = g.getNodeAttribute(center, "x");
    const cy = g.getNodeAttribute(center, "y");
    // direction away from the centroid of the center's other placed neighbors
    let ax = 0, ay = 0, m = 0;
    g.forEachNeighbor(center, (nb, attr) => {
      if (!handles.includes(nb)) { ax += attr.x - cx; ay += attr.y - cy; m += 1; }
    });
    const away = m ? Math.atan2(-ay, -ax) : 0;
    const spread = m ? Math.PI * 1.3 : Math.PI * 2;
    const perRing = 14;
    handles.forEach((h, i) => {
      const ring = Math.floor(i / perRing);
      const inRing = Math.min(perRing, handles.length - ring * perRing);
      const j = i % perRing;
      const r = 6 + ring * 3.5;
      const t = spread === Math.PI * 2 ? j / inRing : (inRing === 1 ? 0.5 : j / (inRing - 1));
      const a = away - spread / 2 + spread * t + (ring % 2) * 0.12;
      g.mergeNodeAttributes(h, { x: cx + r * Math.cos(a), y: cy + r * Math.sin(a) });
    });
    if (g.order <= 3000) this.relax(handles);
  }

  /** Push the given (newly placed) nodes off any node closer than `gap`, a few rounds:
   * arcs opened from different centers can land on each other. O(fresh * order). */
  relax(handles, gap = 2.2, rounds = 12) {
    const g = this.explore;
    const fresh = handles.filter((x) => g.hasNode(x));
    if (!fresh.length) return;
    const all = g.nodes();
    for (let r = 0; r < rounds; r++) {
      let moved = false;
      for (const a of fresh) {
        const pa = g.getNodeAttributes(a);
        let dx = 0, dy = 0;
        for (const b of all) {
          if (b === a) continue;
          const pb = g.getNodeAttributes(b);
          const ex = pa.x - pb.x, ey = pa.y - pb.y;
          const d = Math.hypot(ex, ey);
          if (d < gap) {
            const push = (gap - d) / 2 + 1e-3;
            const ux = d > 1e-6 ? ex / d : Math.cos(all.indexOf(a)), uy = d > 1e-6 ? ey / d : Math.sin(all.indexOf(a));
            dx += ux * push;
            dy += uy * push;
          }
        }
        if (dx || dy) {
          g.mergeNodeAttributes(a, { x: pa.x + dx, y: pa.y + dy });
          moved = true;
        }
      }
      if (!moved) break;
    }
  }

  clearExplore() {
    this.explore.clear();
    this.highlight.clear();
    this.highlightEdges.clear();
    this.selected = null;
  }

  // -- overview mode --------------------------------------------------------------------
  /** Build the overview graph from the server's columnar answer (typed arrays, no copies). */
  loadOverview(data) {
    const g = new Graph({ multi: true, type: "directed" });
    const n = data.nodes;
    const count = n.handle.length;
    const types = data.node_types;
    const colors = types.map(typeColor);
    const maxDeg = Math.max(1, ...n.degree.slice(0, 1));
    for (let i = 0; i < count; i++) {
      const deg = n.degree[i];
      g.addNode(n.handle[i], {
        x: n.x[i], y: -n.y[i],
        size: 1.2 + 7 * Math.sqrt(deg / maxDeg),
        label: n.name[i] && n.name[i] !== n.handle[i] ? n.name[i] : n.handle[i],
        name: n.name[i], kind: types[n.type[i]], belief: n.belief[i], color: colors[n.type[i]],
      });
    }
    const e = data.edges;
    const etypes = data.edge_types;
    for (let k = 0; k < e.src.length; k++) {
      const s = n.handle[e.src[k]], d = n.handle[e.dst[k]], t = etypes[e.type[k]];
      const key = `${s}\u0001${t}\u0001${d}`;
      g.addDirectedEdgeWithKey(key, s, d, { etype: t, size: 0.5, color: "#c3c9d2" }); // unique
    }
    this.overviewGraph = g;
    return g;
  }

  useOverview() {
    if (!this.overviewGraph) return false;
    this.mode = "overview";
    // settings first: each of setSettings and setGraph reprocesses the whole graph
    this.sigma.setSettings({ defaultEdgeType: "thin", defaultNodeType: "point",
      renderEdgeLabels: false, labelRenderedSizeThreshold: 9, hideEdgesOnMove: true });
    this.sigma.setGraph(this.overviewGraph);
    this.sigma.getCamera().setState({ x: 0.5, y: 0.5, ratio: 1, angle: 0 });
    return true;
  }

  // -- highlight, selection, camera ----------------------------------------------------
  setHighlight(handles, edgeKeys = []) {
    this.highlight = new Set(handles);
    this.highlightEdges = new Set(edgeKeys);
    this.sigma.refresh({ skipIndexation: true });
  }

  clearHighlight() {
    this.setHighlight([], []);
  }

  /** Mark the selected node; in the overview only it and the previous one are reprocessed,
   * not the whole graph. */
  select(handle) {
    const prev = this.selected;
    this.selected = handle;
    const g = this.graph;
    if (this.mode === "explore") { // small, and may hold nodes sigma has not indexed yet
      this.sigma.refresh();
      return;
    }
    const nodes = [prev, handle].filter((x) => x && g.hasNode(x));
    this.sigma.refresh({ partialGraph: { nodes }, skipIndexation: true });
  }

  /** Move the camera so that `handles` are in view, keeping some context around them. */
  focusOn(handles, { ratio = null } = {}) {
    const g = this.graph;
    const pts = handles.filter((x) => g.hasNode(x)).map((x) => this.sigma.getNodeDisplayData(x))
      .filter(Boolean);
    if (!pts.length) return;
    const cam = this.sigma.getCamera();
    const xs = pts.map((p) => p.x), ys = pts.map((p) => p.y);
    const x = (Math.min(...xs) + Math.max(...xs)) / 2;
    const y = (Math.min(...ys) + Math.max(...ys)) / 2;
    const span = Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys));
    const r = ratio ?? Math.min(1.2, Math.max(0.35, span * 2.2));
    cam.animate({ x, y, ratio: r }, { duration: 300 });
  }

  fit() {
    this.sigma.getCamera().animate({ x: 0.5, y: 0.5, ratio: 1, angle: 0 }, { duration: 300 });
  }

  /** Where a node is drawn, in CSS pixels relative to the page (for tests and tooltips). */
  screenPosition(handle) {
    const g = this.graph;
    if (!g || !g.hasNode(handle)) return null;
    const vp = this.sigma.graphToViewport(g.getNodeAttributes(handle));
    const rect = this.container.getBoundingClientRect();
    return { x: rect.left + vp.x, y: rect.top + vp.y };
  }
}
