// Point-cloud preview for the node panel: a PointCloud node's npz (array `points`, N x 3
// float32, as ingest/pybullet_objects.py and learners/publish.py write it: an uncompressed zip
// of .npy members) drawn as dots on a 2D canvas, shaded by depth; drag to turn it.

import * as api from "./api.js";
import { h } from "./dom.js";

const W = 260, H = 200;

/** The float32 arrays of an uncompressed npz: {name: {shape, data}}; throws on anything else. */
export function parseNpz(buf) {
  const dv = new DataView(buf);
  const out = {};
  let at = 0;
  while (at + 30 <= buf.byteLength && dv.getUint32(at, true) === 0x04034b50) {
    const method = dv.getUint16(at + 8, true);
    const size = dv.getUint32(at + 18, true);
    const nameLen = dv.getUint16(at + 26, true), extraLen = dv.getUint16(at + 28, true);
    const name = new TextDecoder().decode(new Uint8Array(buf, at + 30, nameLen)).replace(/\.npy$/, "");
    const start = at + 30 + nameLen + extraLen;
    if (method !== 0) throw new Error(`npz member ${name} is compressed (method ${method})`);
    out[name] = parseNpy(buf.slice(start, start + size), name);
    at = start + size;
  }
  return out;
}

function parseNpy(buf, name) {
  const dv = new DataView(buf);
  const major = dv.getUint8(6);
  const hlen = major === 1 ? dv.getUint16(8, true) : dv.getUint32(8, true);
  const off = major === 1 ? 10 : 12;
  const header = new TextDecoder().decode(new Uint8Array(buf, off, hlen));
  if (!/'descr':\s*'<f4'/.test(header) || /'fortran_order':\s*True/.test(header)) {
    throw new Error(`npz member ${name} is not a C-order float32 array`);
  }
  const shape = (header.match(/'shape':\s*\(([^)]*)\)/) || [, ""])[1]
    .split(",").map((s) => s.trim()).filter(Boolean).map(Number);
  return { shape, data: new Float32Array(buf.slice(off + hlen)) };
}

/** A canvas that loads the npz at `url` and draws its `points` (drag turns the view). */
export function pointCloudView(url) {
  const canvas = h("canvas", { id: "pointcloud-preview", width: W, height: H, title: "drag to turn",
    style: "display:block;border:1px solid var(--line);border-radius:4px;background:#f7f8fa;cursor:grab" });
  let pts = null, yaw = 0.6;
  const draw = () => {
    const ctx = canvas.getContext("2d");
    ctx.clearRect(0, 0, W, H);
    if (!pts) return;
    const n = pts.length / 3;
    const c = [0, 0, 0];
    for (let i = 0; i < n; i++) for (let k = 0; k < 3; k++) c[k] += pts[3 * i + k] / n;
    const cy = Math.cos(yaw), sy = Math.sin(yaw), pitch = 0.45, cp = Math.cos(pitch), sp = Math.sin(pitch);
    const proj = [];
    let r = 1e-9;
    for (let i = 0; i < n; i++) {
      const x = pts[3 * i] - c[0], y = pts[3 * i + 1] - c[1], z = pts[3 * i + 2] - c[2];
      const u = cy * x - sy * y, d = sy * x + cy * y; // turn about z (up), then tilt
      const v = cp * z - sp * d, depth = sp * z + cp * d;
      proj.push([u, v, depth]);
      r = Math.max(r, Math.abs(u), Math.abs(v));
    }
    const s = (Math.min(W, H) / 2 - 8) / r;
    proj.sort((a, b) => b[2] - a[2]); // far first
    for (const [u, v, depth] of proj) {
      const t = Math.max(0, Math.min(1, 0.5 - depth / (2 * r)));
      ctx.fillStyle = `rgb(${Math.round(40 + 40 * t)},${Math.round(90 + 60 * t)},${Math.round(160 + 80 * t)})`;
      ctx.fillRect(W / 2 + u * s - 1, H / 2 - v * s - 1, 2, 2);
    }
  };
  let dragX = null;
  canvas.addEventListener("pointerdown", (ev) => { dragX = ev.clientX; canvas.setPointerCapture(ev.pointerId); });
  canvas.addEventListener("pointermove", (ev) => {
    if (dragX === null) return;
    yaw += (ev.clientX - dragX) * 0.01;
    dragX = ev.clientX;
    draw();
  });
  canvas.addEventListener("pointerup", () => { dragX = null; });
  fetch(url, { credentials: "same-origin" })
    .then((r) => { if (!r.ok) throw new Error(`${r.status}`); return r.arrayBuffer(); })
    .then((buf) => {
      const arr = parseNpz(buf).points;
      if (!arr || arr.shape.length !== 2 || arr.shape[1] !== 3) throw new Error("no N x 3 'points' array");
      pts = arr.data;
      canvas.dataset.points = String(arr.shape[0]);
      draw();
    })
    .catch((e) => { canvas.dataset.error = e.message; canvas.replaceWith(h("div.muted", { text: `point cloud: ${e.message}` })); });
  return canvas;
}

/** The preview for a node: its own cloud (a PointCloud node) or its Has3DShape neighbor's. */
export function shapePreview(n, edges) {
  const wrap = h("div.shape-preview");
  const own = n.type === "PointCloud" && (n.media || [])[0];
  if (own) {
    wrap.append(pointCloudView(api.mediaUrl(own)));
    return wrap;
  }
  const e = edges.find((x) => x.type === "Has3DShape" && x.src === n.handle);
  if (!e) return null;
  api.node(e.dst, { limit: 1 }).then((nb) => {
    const key = (nb.node.media || [])[0];
    if (key) wrap.append(pointCloudView(api.mediaUrl(key)));
  }).catch(() => { /* the preview is optional */ });
  return wrap;
}
