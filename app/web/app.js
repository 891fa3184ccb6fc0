// kinserve's page: a client of the service's public endpoints like any other. No libraries.
// Every string from the service reaches the page as text (el() or textContent), never as markup:
// nothing here uses innerHTML, insertAdjacentHTML or outerHTML.
"use strict";

const $ = (id) => document.getElementById(id);
const ROWS = ["vx", "vy", "vz", "wx", "wy", "wz"];
const WRENCH = ["fx", "fy", "fz", "nx", "ny", "nz"];
const NEAR_SINGULAR = 0.02; // σmin/σmax below this: "near a singularity"

const state = {
  robot: null, // robot summary
  q: [],
  view: { az: -0.8, el: 0.45, zoom: 1 },
  poses: null, // frame name → 4×4
  ellipsoid: null, // {radii, axes}
  seq: 0, // latest update issued
  timer: null,
  map: null, // {xs, ys, w, jx, jy}
};

// An element with properties (className, title, …) and children; strings become text nodes.
function el(tag, props = {}, ...children) {
  const e = Object.assign(document.createElement(tag), props);
  e.append(...children);
  return e;
}

// ---------------------------------------------------------------- requests (with the API token, when the service wants one)
const TOKEN_KEY = "kinserve-token";
let asking = null; // the open token question, shared by every request that needs it

function askToken(refused) {
  asking ??= new Promise((resolve) => {
    const dialog = $("token-dialog");
    $("token-message").textContent = refused
      ? "The service refused this token. Enter it again:"
      : "This service needs an API token (KINSERVE_API_TOKEN):";
    $("token-input").value = "";
    dialog.addEventListener("close", () => {
      asking = null;
      const token = dialog.returnValue === "ok" ? $("token-input").value.trim() : "";
      if (token) sessionStorage.setItem(TOKEN_KEY, token);
      resolve(Boolean(token));
    }, { once: true });
    dialog.showModal();
  });
  return asking;
}

// fetch() with the token; a 401 asks for a token (once for all requests waiting) and tries again.
async function request(path, init = {}) {
  for (;;) {
    const token = sessionStorage.getItem(TOKEN_KEY);
    const headers = new Headers(init.headers);
    if (token) headers.set("authorization", `Bearer ${token}`);
    const r = await fetch(path, { ...init, headers });
    if (r.status !== 401) return r;
    if (sessionStorage.getItem(TOKEN_KEY) !== token) continue; // a new token arrived meanwhile
    if (!(await askToken(token !== null))) return r; // cancelled: the 401 stands
  }
}

function detailText(detail, status) {
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) { // validation errors: one "field: message (got input)" each
    return detail.map((d) => `${d.field ?? (d.loc || []).join(".")}: ${d.msg}${d.input === undefined ? "" : ` (got ${d.input})`}`).join("; ");
  }
  return detail === undefined ? `HTTP ${status}` : JSON.stringify(detail);
}

// GET without a body, POST with one (JSON, or a FormData as multipart).
async function api(path, body) {
  const init = body === undefined ? {}
    : body instanceof FormData ? { method: "POST", body }
    : { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) };
  const r = await request(path, init);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(detailText(data.detail, r.status));
  return data;
}

const showError = (box, err) => box.replaceChildren(el("span", { className: "error" }, err.message));

const fmt = (x, d = 4) => (x === null || x === undefined ? "—" : Number(x).toFixed(d));

// ---------------------------------------------------------------- robots
async function listRobots(select) {
  const [catalog, loaded] = await Promise.all([api("/robots/catalog"), api("/robots")]);
  const sel = $("robot");
  sel.replaceChildren();
  const group = (label, items) => {
    const g = document.createElement("optgroup");
    g.label = label;
    for (const [value, text] of items) g.append(new Option(text, value));
    sel.append(g);
  };
  group("built-in", catalog.map((e) => [e.name, `${e.name} (${e.dof} DoF, ${e.source})`]));
  const own = loaded.filter((r) => !r.builtin);
  if (own.length) group("loaded", own.map((r) => [r.id, `${r.name} (${r.dof} DoF) ${r.id}`]));
  sel.value = select || (state.robot ? state.robot.id : "puma560");
  if (!sel.value) sel.selectedIndex = 0;
}

function limits(joint) {
  const unbounded = joint.type === "prismatic" ? 1 : Math.PI;
  return [joint.lower ?? -unbounded, joint.upper ?? unbounded];
}

async function selectRobot(id) {
  state.robot = await api(`/robots/${encodeURIComponent(id)}`);
  state.q = state.robot.joints.map((j) => {
    const [lo, hi] = limits(j);
    return lo <= 0 && 0 <= hi ? 0 : (lo + hi) / 2;
  });
  state.map = null;
  $("tip-name").textContent = state.robot.tip_frame;
  buildSliders();
  buildMapSelectors();
  clearMap();
  document.body.dataset.robot = state.robot.id; // ready: sliders belong to this robot
  schedule(0);
}

// ---------------------------------------------------------------- sliders
function buildSliders() {
  const box = $("joints");
  box.replaceChildren();
  state.robot.joints.forEach((j, k) => {
    const [lo, hi] = limits(j);
    const row = document.createElement("div");
    row.className = "joint";
    const name = document.createElement("span");
    name.className = "name";
    name.textContent = j.name;
    name.title = `${j.name} (${j.type})`;
    const input = document.createElement("input");
    Object.assign(input, { type: "range", min: lo, max: hi, step: "any", value: state.q[k] });
    input.dataset.joint = String(k);
    input.setAttribute("aria-label", j.name);
    const out = document.createElement("output");
    input.addEventListener("input", () => {
      state.q[k] = Number(input.value);
      showValue(k);
      schedule();
    });
    row.append(name, input, out);
    box.append(row);
    showValue(k);
  });
}

function showValue(k) {
  const joint = state.robot.joints[k];
  const out = $("joints").children[k].querySelector("output");
  const v = state.q[k];
  if (joint.type === "prismatic") out.textContent = `${v.toFixed(3)} m`;
  else out.textContent = $("degrees").checked ? `${((v * 180) / Math.PI).toFixed(1)}°` : `${v.toFixed(3)} rad`;
}

function setQ(q) {
  state.q = q;
  [...$("joints").querySelectorAll("input")].forEach((input, k) => {
    input.value = q[k];
    showValue(k);
  });
  schedule(0);
}

// ---------------------------------------------------------------- live update (debounced, latest wins)
function schedule(delay = 60) {
  clearTimeout(state.timer);
  state.timer = setTimeout(update, delay);
}

function wrenchValues() {
  return [...$("wrench").querySelectorAll("input")].map((i) => Number(i.value) || 0);
}

async function update() {
  if (!state.robot) return;
  const seq = ++state.seq;
  const id = encodeURIComponent(state.robot.id);
  const q = state.q.slice();
  const reference = $("reference").value;
  try {
    const [fk, jac, cond, ell, tq] = await Promise.all([
      api(`/robots/${id}/fk`, { q, frames: "all" }),
      api(`/robots/${id}/jacobian`, { q, reference }),
      api(`/robots/${id}/conditioning`, { q, gradient: false }),
      api(`/robots/${id}/conditioning`, { q, rows: "translation", gradient: false }),
      api(`/robots/${id}/torques`, { q, wrench: wrenchValues(), gravity: $("gravity").checked && state.robot.has_inertia }),
    ]);
    if (seq !== state.seq) return; // a newer configuration is on its way
    state.poses = Object.fromEntries(Object.entries(fk.poses).map(([k, p]) => [k, p.matrix]));
    state.ellipsoid = ell.ellipsoid;
    showPose(jac.pose);
    showJacobian(jac, q);
    showConditioning(cond);
    showTorques(tq);
    draw();
    if (state.map) drawMap();
    document.body.dataset.updated = String(seq);
  } catch (err) {
    if (seq === state.seq) showError($("conditioning"), err);
  }
}

// A table row: a heading cell, then one cell per number.
const numberRow = (head, xs, d) => el("tr", {}, el("th", {}, head), ...xs.map((x) => el("td", {}, fmt(x, d))));

function showPose(pose) {
  $("pose").replaceChildren(
    numberRow("xyz (m)", pose.translation),
    numberRow("rpy (rad)", pose.rpy),
    numberRow("quat xyzw", pose.quaternion),
  );
}

function showJacobian(jac, q) {
  const head = el("tr", {}, el("th"), ...jac.joint_names.map((n) => el("th", { title: n }, n)));
  $("jacobian").replaceChildren(head, ...jac.jacobian.map((row, i) => numberRow(jac.rows[i], row)));
  $("jacobian").dataset.q = JSON.stringify(q); // the configuration these numbers belong to
  $("jacobian").dataset.reference = jac.reference;
}

function showConditioning(c) {
  const warn = $("warning");
  if (c.is_singular) {
    warn.hidden = false;
    warn.className = "warning";
    warn.textContent = `Singular configuration: rank ${c.rank} of ${c.singular_values.length}; some tip motions are impossible here.`;
  } else if (c.inverse_condition < NEAR_SINGULAR) {
    warn.hidden = false;
    warn.className = "warning near";
    warn.textContent = `Near a singularity: condition number ${fmt(c.condition_number, 1)}.`;
  } else {
    warn.hidden = true;
  }
  const item = (label, value, id = "") => el("tr", {}, el("th", {}, label), el("td", id ? { id } : {}, value));
  $("conditioning").replaceChildren(el("table", {},
    item("condition number", fmt(c.condition_number, 3), "cond-number"),
    item("manipulability √det(JJᵀ)", fmt(c.manipulability, 6), "manipulability"),
    item("determinant", fmt(c.determinant, 6)),
    item("rank", String(c.rank)),
  ));
  const smax = Math.max(...c.singular_values, 1e-12);
  $("singular-bars").replaceChildren(...c.singular_values.map((s, i) => {
    const fill = el("div", { className: "fill" });
    fill.style.width = `${(100 * s) / smax}%`; // a CSSOM property, which the page's CSP allows (a style="" attribute it would not)
    return el("div", { className: "bar" }, el("span", {}, `σ${i + 1}`), fill, el("span", {}, fmt(s)));
  }));
}

function showTorques(t) {
  $("torques").replaceChildren(...t.joint_names.map((n, k) => numberRow(n, [t.tau[k]])));
}

// ---------------------------------------------------------------- 3D view: a stick figure, orthographic
function project(p, canvas) {
  const { az, el, zoom } = state.view;
  const x1 = Math.cos(az) * p[0] - Math.sin(az) * p[1];
  const y1 = Math.sin(az) * p[0] + Math.cos(az) * p[1];
  const depth = Math.cos(el) * y1 - Math.sin(el) * p[2];
  const up = Math.sin(el) * y1 + Math.cos(el) * p[2];
  const s = (zoom * Math.min(canvas.width, canvas.height)) / (1.8 * state.extent);
  return [canvas.width / 2 + s * x1, canvas.height * 0.62 - s * up, depth];
}

function draw() {
  const canvas = $("view"), ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!state.poses) return;
  const pos = Object.fromEntries(Object.entries(state.poses).map(([k, T]) => [k, [T[0][3], T[1][3], T[2][3]]]));
  state.extent = Math.max(0.3, ...Object.values(pos).map((p) => Math.hypot(...p)));
  const P = (p) => project(p, canvas);
  // ground grid
  ctx.strokeStyle = "#e4e7ec";
  ctx.lineWidth = 1;
  const g = state.extent;
  for (let i = -4; i <= 4; i++) {
    line(ctx, P([(i * g) / 4, -g, 0]), P([(i * g) / 4, g, 0]));
    line(ctx, P([-g, (i * g) / 4, 0]), P([g, (i * g) / 4, 0]));
  }
  // links: each frame joined to its parent frame
  ctx.strokeStyle = "#3b4656";
  ctx.lineWidth = 3;
  for (const [name, parent] of Object.entries(state.robot.frame_parents)) {
    if (parent && pos[name] && pos[parent]) line(ctx, P(pos[parent]), P(pos[name]));
  }
  ctx.fillStyle = "#3b4656";
  for (const p of Object.values(pos)) {
    const [x, y] = P(p);
    ctx.fillRect(x - 2, y - 2, 4, 4);
  }
  // tip frame axes
  const tip = state.poses[state.robot.tip_frame];
  const o = pos[state.robot.tip_frame];
  const len = 0.15 * state.extent;
  ["#d33", "#2a2", "#23d"].forEach((color, c) => {
    ctx.strokeStyle = color;
    ctx.lineWidth = 2;
    line(ctx, P(o), P([o[0] + len * tip[0][c], o[1] + len * tip[1][c], o[2] + len * tip[2][c]]));
  });
  // velocity manipulability ellipsoid of the tip (translation rows): its three principal ellipses
  if (state.ellipsoid && state.ellipsoid.radii.length === 3) {
    const { radii, axes } = state.ellipsoid;
    const scale = (0.25 * state.extent) / Math.max(...radii, 1e-9);
    ctx.strokeStyle = "rgba(42,109,244,0.8)";
    ctx.lineWidth = 1.5;
    for (const [a, b] of [[0, 1], [1, 2], [0, 2]]) {
      ctx.beginPath();
      for (let t = 0; t <= 64; t++) {
        const th = (2 * Math.PI * t) / 64;
        const ca = Math.cos(th) * radii[a] * scale, sb = Math.sin(th) * radii[b] * scale;
        const p = [0, 1, 2].map((i) => o[i] + ca * axes[a][i] + sb * axes[b][i]);
        const [x, y] = P(p);
        t ? ctx.lineTo(x, y) : ctx.moveTo(x, y);
      }
      ctx.stroke();
    }
  }
}

function line(ctx, a, b) {
  ctx.beginPath();
  ctx.moveTo(a[0], a[1]);
  ctx.lineTo(b[0], b[1]);
  ctx.stroke();
}

function setupView() {
  const canvas = $("view");
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    state.view.az += (e.clientX - drag[0]) * 0.01;
    state.view.el = Math.max(-1.5, Math.min(1.5, state.view.el + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    draw();
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    state.view.zoom = Math.max(0.2, Math.min(8, state.view.zoom * Math.exp(-e.deltaY * 0.001)));
    draw();
  }, { passive: false });
}

// ---------------------------------------------------------------- manipulability map
function buildMapSelectors() {
  for (const [id, pick] of [["map-x", 0], ["map-y", 1]]) {
    const sel = $(id);
    sel.replaceChildren();
    state.robot.joints.forEach((j, k) => sel.append(new Option(j.name, String(k))));
    sel.value = String(Math.min(pick, state.robot.joints.length - 1));
  }
}

function clearMap() {
  const c = $("map");
  c.getContext("2d").clearRect(0, 0, c.width, c.height);
  $("map-legend").textContent = "";
  delete c.dataset.rendered;
}

async function computeMap() {
  const jx = Number($("map-x").value), jy = Number($("map-y").value);
  const n = 31;
  const [x0, x1] = limits(state.robot.joints[jx]), [y0, y1] = limits(state.robot.joints[jy]);
  const xs = [...Array(n).keys()].map((i) => x0 + ((x1 - x0) * i) / (n - 1));
  const ys = [...Array(n).keys()].map((i) => y0 + ((y1 - y0) * i) / (n - 1));
  const qs = [];
  for (const y of ys) for (const x of xs) {
    const q = state.q.slice();
    q[jx] = x;
    q[jy] = y;
    qs.push(q);
  }
  $("map-legend").textContent = "computing…";
  const res = await api(`/robots/${encodeURIComponent(state.robot.id)}/conditioning`, { qs, gradient: false });
  state.map = { xs, ys, w: res.manipulability, jx, jy };
  drawMap();
}

function color(t) { // dark blue → yellow
  const stops = [[0.27, 0.0, 0.33], [0.23, 0.32, 0.55], [0.13, 0.57, 0.55], [0.37, 0.79, 0.38], [0.99, 0.91, 0.14]];
  const x = Math.max(0, Math.min(0.9999, t)) * (stops.length - 1), i = Math.floor(x), f = x - i;
  return stops[i].map((c, k) => Math.round(255 * (c + f * (stops[i + 1][k] - c))));
}

function drawMap() {
  const { xs, ys, w, jx, jy } = state.map;
  const canvas = $("map"), ctx = canvas.getContext("2d");
  const n = xs.length, cw = canvas.width / n, ch = canvas.height / ys.length;
  const wmax = Math.max(...w, 1e-12);
  for (let r = 0; r < ys.length; r++) for (let c = 0; c < n; c++) {
    const [R, G, B] = color(Math.sqrt(w[r * n + c] / wmax));
    ctx.fillStyle = `rgb(${R},${G},${B})`;
    ctx.fillRect(c * cw, canvas.height - (r + 1) * ch, cw + 1, ch + 1);
  }
  // the current configuration
  const px = ((state.q[jx] - xs[0]) / (xs[n - 1] - xs[0])) * canvas.width;
  const py = canvas.height - ((state.q[jy] - ys[0]) / (ys[ys.length - 1] - ys[0])) * canvas.height;
  ctx.strokeStyle = "#fff";
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.arc(px, py, 6, 0, 2 * Math.PI);
  ctx.stroke();
  const names = state.robot.joints;
  $("map-legend").textContent = wmax < 1e-9
    ? `x: ${names[jx].name}, y: ${names[jy].name}: w = 0 over the whole slice (the other joints hold the arm at a singularity)`
    : `x: ${names[jx].name}, y: ${names[jy].name}; colour: √(w / ${wmax.toPrecision(3)}), dark = near singular; ○ = current q`;
  canvas.dataset.rendered = String(w.length);
}

// ---------------------------------------------------------------- wiring
function setup() {
  $("wrench").replaceChildren(...WRENCH.map((n, i) => {
    const input = el("input", { type: "number", step: "any", value: i === 2 ? "-10" : "0" });
    input.setAttribute("aria-label", n);
    return el("label", {}, n, input);
  }));
  $("wrench").addEventListener("input", () => schedule());
  $("gravity").addEventListener("change", () => schedule(0));
  $("reference").addEventListener("change", () => schedule(0));
  $("degrees").addEventListener("change", () => state.robot.joints.forEach((_, k) => showValue(k)));
  $("zero").addEventListener("click", () => setQ(state.robot.joints.map((j) => { const [lo, hi] = limits(j); return Math.min(hi, Math.max(lo, 0)); })));
  $("random").addEventListener("click", () => setQ(state.robot.joints.map((j) => { const [lo, hi] = limits(j); return lo + Math.random() * (hi - lo); })));
  $("robot").addEventListener("change", (e) => selectRobot(e.target.value).catch((err) => showError($("conditioning"), err)));
  $("map-draw").addEventListener("click", () => computeMap().catch((err) => { $("map-legend").textContent = err.message; }));
  const load = async (body) => {
    try {
      const data = await api(body instanceof FormData ? "/robots/upload" : "/robots", body);
      $("load-status").textContent = `loaded ${data.name} as ${data.id}`;
      await listRobots(data.id);
      await selectRobot(data.id);
    } catch (err) {
      showError($("load-status"), err);
    }
  };
  $("urdf-file").addEventListener("change", (e) => {
    const file = e.target.files[0];
    if (!file) return;
    const form = new FormData();
    form.append("file", file);
    e.target.value = ""; // the same file may be picked again
    load(form);
  });
  $("dh-load").addEventListener("click", () => {
    let dh;
    try {
      dh = JSON.parse($("dh-text").value);
    } catch (err) {
      showError($("load-status"), err);
      return;
    }
    load({ dh });
  });
  setupView();
}

(async () => {
  setup();
  await listRobots();
  await selectRobot($("robot").value);
})().catch((err) => showError($("conditioning"), err));
