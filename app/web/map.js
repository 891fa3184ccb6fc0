// The manipulability map: w = √det(J·Jᵀ) of the selected rows over a grid of two joints (the others held at the
// current q), drawn with axis ticks in the joints' units and a colour bar.
import { $ } from "./api.js";

export const GRID = 31;
const M = { left: 46, right: 64, top: 10, bottom: 38 }; // plot margins, px

export function colour(t) { // dark blue → yellow (viridis-like)
  const stops = [[0.27, 0.0, 0.33], [0.23, 0.32, 0.55], [0.13, 0.57, 0.55], [0.37, 0.79, 0.38], [0.99, 0.91, 0.14]];
  const x = Math.max(0, Math.min(0.9999, t)) * (stops.length - 1), i = Math.floor(x), f = x - i;
  return stops[i].map((c, k) => Math.round(255 * (c + f * (stops[i + 1][k] - c))));
}

// About five round tick values covering [lo, hi].
export function ticks(lo, hi, count = 5) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / count, p = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * p).find((s) => s >= raw) ?? raw;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * span; v += step) out.push(Math.abs(v) < 1e-12 ? 0 : v);
  return out;
}

const label = (v) => String(Number(v.toPrecision(4)));

// map: {xs, ys, w, jx, jy}; unit(k): [factor, name] for joint k's axis (e.g. [180/π, "°"]); q: the current q.
export function drawMap(canvas, map, unit, q, names) {
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height, pw = W - M.left - M.right, ph = H - M.top - M.bottom;
  ctx.clearRect(0, 0, W, H);
  const { xs, ys, w, jx, jy } = map;
  const n = xs.length, cw = pw / n, ch = ph / ys.length;
  const wmax = Math.max(...w, 0);
  for (let r = 0; r < ys.length; r++) for (let c = 0; c < n; c++) {
    const [R, G, B] = colour(wmax > 0 ? Math.sqrt(w[r * n + c] / wmax) : 0);
    ctx.fillStyle = `rgb(${R},${G},${B})`;
    ctx.fillRect(M.left + c * cw, M.top + ph - (r + 1) * ch, cw + 0.6, ch + 0.6);
  }
  // axes and ticks, in the joints' units
  ctx.strokeStyle = "#6b7585";
  ctx.fillStyle = "#1d2430";
  ctx.font = "11px system-ui, sans-serif";
  ctx.lineWidth = 1;
  ctx.strokeRect(M.left, M.top, pw, ph);
  const [fx, ux] = unit(jx), [fy, uy] = unit(jy);
  const X = (v) => M.left + ((v - xs[0]) / (xs[n - 1] - xs[0])) * pw;
  const Y = (v) => M.top + ph - ((v - ys[0]) / (ys[ys.length - 1] - ys[0])) * ph;
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  for (const t of ticks(xs[0] * fx, xs[n - 1] * fx)) {
    const x = X(t / fx);
    ctx.beginPath(); ctx.moveTo(x, M.top + ph); ctx.lineTo(x, M.top + ph + 4); ctx.stroke();
    ctx.fillText(label(t), x, M.top + ph + 6);
  }
  ctx.fillText(`${names[jx]} (${ux})`, M.left + pw / 2, H - 14);
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  for (const t of ticks(ys[0] * fy, ys[ys.length - 1] * fy)) {
    const y = Y(t / fy);
    ctx.beginPath(); ctx.moveTo(M.left - 4, y); ctx.lineTo(M.left, y); ctx.stroke();
    ctx.fillText(label(t), M.left - 6, y);
  }
  ctx.save();
  ctx.translate(11, M.top + ph / 2);
  ctx.rotate(-Math.PI / 2);
  ctx.textAlign = "center";
  ctx.fillText(`${names[jy]} (${uy})`, 0, 0);
  ctx.restore();
  // colour bar: w from 0 to wmax (the colour is √(w/wmax), so the ticks are not evenly spaced)
  const bx = W - M.right + 12, bw = 12;
  for (let i = 0; i < ph; i++) {
    const [R, G, B] = colour(1 - i / ph);
    ctx.fillStyle = `rgb(${R},${G},${B})`;
    ctx.fillRect(bx, M.top + i, bw, 1.5);
  }
  ctx.strokeRect(bx, M.top, bw, ph);
  ctx.fillStyle = "#1d2430";
  ctx.textAlign = "left";
  for (const f of [0, 0.25, 0.5, 1]) {
    const y = M.top + ph * (1 - Math.sqrt(f));
    ctx.beginPath(); ctx.moveTo(bx + bw, y); ctx.lineTo(bx + bw + 3, y); ctx.stroke();
    ctx.fillText((f * wmax).toPrecision(2), bx + bw + 5, y);
  }
  // the current configuration
  ctx.strokeStyle = "#fff";
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.arc(X(q[jx]), Y(q[jy]), 6, 0, 2 * Math.PI);
  ctx.stroke();
  canvas.dataset.rendered = String(w.length);
  return wmax;
}

export function clearMap() {
  const c = $("map");
  c.getContext("2d").clearRect(0, 0, c.width, c.height);
  $("map-legend").textContent = "";
  delete c.dataset.rendered;
}
