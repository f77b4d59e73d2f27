// The HTTP API as the visualizer uses it. Every call returns plain JSON or throws an
// ApiError built from the API's one error envelope {"error": {type, message, details}}.

export class ApiError extends Error {
  constructor(status, type, message, details) {
    super(message);
    this.status = status;
    this.type = type;
    this.details = details;
  }
}

// The API key never lives where page scripts can read it: login() hands it to the server,
// which keeps it in an HttpOnly, SameSite=Strict cookie; every call says it comes from the
// visualizer (UI_HEADER), without which the cookie does not count for writes.
const UI_HEADER = "X-RoboBrain-UI";
const OLD_KEY_STORAGE = "robobrain.apiKey"; // where earlier versions kept the key

/** Start a session with `key` (empty: end it); resolves to {role, user, authenticated}. */
export async function login(key) {
  if (!key) {
    await call("DELETE", "/session");
    return call("GET", "/session");
  }
  return call("POST", "/session", { key });
}

/** The role of this browser's session: {role, user, authenticated}. */
export async function session() {
  return call("GET", "/session");
}

/** Move a key left in localStorage by an earlier version into the cookie, then erase it. */
export async function migrateStoredKey() {
  let old = "";
  try {
    old = localStorage.getItem(OLD_KEY_STORAGE) || "";
    localStorage.removeItem(OLD_KEY_STORAGE);
  } catch {
    return;
  }
  if (old) {
    try {
      await login(old);
    } catch {
      /* a key no longer valid: dropped */
    }
  }
}

async function call(method, path, body, { signal } = {}) {
  const headers = { Accept: "application/json", [UI_HEADER]: "1" };
  const init = { method, headers, signal, credentials: "same-origin" };
  if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const res = await fetch(path, init);
  const text = await res.text();
  let data = null;
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = { raw: text };
    }
  }
  if (!res.ok) {
    const err = (data && data.error) || {};
    throw new ApiError(res.status, err.type || `http_${res.status}`,
      err.message || `${method} ${path} failed with ${res.status}`, err.details);
  }
  return data;
}

const enc = encodeURIComponent;

/** Nodes matching a name or handle (prefix and fuzzy). */
export async function search(q, limit = 12, opts = {}) {
  const data = await call("GET", `/search?q=${enc(q)}&limit=${limit}`, undefined, opts);
  return normalizeHits(data);
}

export function normalizeHits(data) {
  if (Array.isArray(data)) return data;
  return (data && (data.results || data.hits || data.nodes || data.items)) || [];
}

/** A node with one page of its neighborhood: {node, edges, counts, total, nextOffset}. */
export async function node(handle, { limit = 25, offset = 0, type = null } = {}) {
  let url = `/nodes/${enc(handle)}?limit=${limit}&offset=${offset}`;
  if (type) url += `&type=${enc(type)}`;
  return normalizeNeighborhood(await call("GET", url), offset, limit);
}

export function normalizeNeighborhood(data, offset, limit) {
  const node = data.node || data;
  const neighbors = {};
  const nb = data.neighbors || data.nodes || {};
  for (const n of Array.isArray(nb) ? nb : Object.values(nb)) {
    if (n && n.handle) neighbors[n.handle] = n;
  }
  const edges = (data.edges || []).map((e) => {
    const edge = e.edge || e; // an edge may carry its far end inline: {edge, node}
    const other = e.node || e.other;
    if (other && other.handle) neighbors[other.handle] = other;
    return edge;
  });
  const counts = typeCounts(data.counts || {});
  const page = data.page || {};
  const total = page.total ?? data.total ?? edges.length;
  let next = page.next_offset;
  if (next === undefined) next = offset + edges.length < total ? offset + edges.length : null;
  const evidence = data.evidence || {};
  return { node, edges, neighbors, counts, total, degree: data.degree ?? total, nextOffset: next, limit, evidence };
}

/** Edge counts per type, {type: {out, in, total}}, from {out: {type: n}, in: {type: n}}. */
export function typeCounts(counts) {
  const out = {};
  const dirs = counts.out || counts.in ? counts : { out: counts };
  for (const dir of ["out", "in"]) {
    for (const [t, n] of Object.entries(dirs[dir] || {})) {
      const c = (out[t] = out[t] || { out: 0, in: 0, total: 0 });
      c[dir] += n;
      c.total += n;
    }
  }
  return out;
}

/** Approve or disapprove a node ({handle}) or an edge ({src, type, dst}). */
export async function feedback(target, verdict) {
  return call("POST", "/feedback", { target, verdict });
}

export async function addEdge(edge) {
  return call("POST", "/edits", { op: "add_edge", edge });
}

export async function deleteEdge(edge) {
  return call("POST", "/edits", { op: "delete_edge", edge: { src: edge.src, type: edge.type, dst: edge.dst } });
}

export async function rql(program, params = {}) {
  return call("POST", "/rql", { program, params });
}

export async function graphTypes() {
  return call("GET", "/graph/types");
}

export async function overview() {
  return call("GET", "/graph/overview");
}

export async function stats() {
  return call("GET", "/stats");
}

export function feedUrl(id) {
  return `/feeds/${enc(id)}`;
}

/** A contributor's back pointer as a link target, only when it is http(s) (never javascript:). */
export function safeLink(url) {
  try {
    const u = new URL(url, window.location.href);
    return u.protocol === "http:" || u.protocol === "https:" ? u.href : null;
  } catch {
    return null;
  }
}

export function mediaUrl(ref) {
  const key = typeof ref === "string" ? ref : ref.key || ref.hash || ref.id;
  if (typeof ref === "object" && ref.url) return ref.url;
  return `/media/${enc(key)}`;
}

// -- the work list (docs/golden.md): held feeds and unanswered questions ------------------
export async function gaps(limit = 20) {
  return call("GET", `/gaps?limit=${limit}`);
}

export async function golden() {
  return call("GET", "/golden");
}

export async function holds() {
  return call("GET", "/golden/holds");
}

export async function approveFeed(id) {
  return call("POST", `/feeds/${enc(id)}/approve`);
}

export async function submitFeed(feed) {
  return call("POST", "/feeds", feed);
}

export async function feedStatus(id) {
  return call("GET", `/feeds/${enc(id)}`);
}

// -- PlanIt labelling (docs/planit.md): trajectories to label and a contributor's labels ----
export async function labelTasks(limit = 100) {
  return call("GET", `/labels/tasks?limit=${limit}`);
}

export async function postLabel(trajectory, labels, contributor) {
  return call("POST", "/labels", { trajectory, labels, contributor: contributor || undefined });
}

export async function storedLabels(trajectory) {
  return call("GET", `/labels?trajectory=${enc(trajectory)}`);
}
