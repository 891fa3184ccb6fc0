// kinserve's page: a client of the service's public endpoints like any other (three.js and urdf-loader, vendored,
// draw the robot). Every string from the service reaches the page as text (el() or textContent), never as markup.
import { $, api, el, fmt, pages, showError } from "./api.js";
import { GRID, clearMap, drawMap } from "./map.js";
import { View } from "./scene.js";

const ROWS = ["vx", "vy", "vz", "wx", "wy", "wz"];
const ROW_TITLES = {
  vx: "linear velocity along world x (m/s)", vy: "linear velocity along world y (m/s)", vz: "linear velocity along world z (m/s)",
  wx: "angular velocity about world x (rad/s)", wy: "angular velocity about world y (rad/s)", wz: "angular velocity about world z (rad/s)",
};
const WRENCH = [["fx", "N"], ["fy", "N"], ["fz", "N"], ["nx", "N·m"], ["ny", "N·m"], ["nz", "N·m"]];
const NEAR_SINGULAR = 0.02; // σmin/σmax below this: "near a singularity"
const DEG = 180 / Math.PI;

const state = {
  robot: null, // robot summary
  q: [],
  rows: [], // rows of J analysed (conditioning, ellipsoid, map)
  poses: null, // frame name → 4×4
  seq: 0, // latest update issued
  timer: null,
  map: null, // {xs, ys, w, jx, jy}
  selection: 0, // bumped per robot choice: answers for an earlier robot are dropped
  ik: { busy: false, pending: null, count: 0, last: null },
  ellipsoid: { kind: "none", radii: [] },
  mapPicked: false, // the person chose the map's two joints: the page stops choosing them
  collisionGeometry: null, // the robot choice (state.selection) whose collision shapes the view holds
};
let view = null;

// ---------------------------------------------------------------- robots
async function listRobots(select) {
  const [catalog, loaded] = await Promise.all([api("/robots/catalog"), pages("/robots?view=compact")]);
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
  const first = catalog.some((e) => e.name === "ur5") ? "ur5" : catalog[0]?.name;
  sel.value = select || (state.robot ? state.robot.id : first);
  if (!sel.value) sel.value = first;
}

function limits(joint) {
  const unbounded = joint.type === "prismatic" ? 1 : Math.PI;
  return [joint.lower ?? -unbounded, joint.upper ?? unbounded];
}

const hasMeshes = (robot) => robot.has_meshes === true; // the curated built-in URDF arms; others draw link frames

async function selectRobot(id) {
  const selection = ++state.selection;
  const robot = await api(`/robots/${encodeURIComponent(id)}`);
  if (selection !== state.selection) return;
  state.robot = robot;
  state.q = robot.opening_q.slice();
  state.rows = robot.task_rows.slice();
  state.map = null;
  state.mapPicked = false;
  $("tip-name").textContent = robot.tip_frame;
  $("robot-note").textContent = `opens at ${robot.opening_source === "default" ? "the default pose" : `the SRDF pose "${robot.opening_source.slice(5)}"`}`;
  $("opening").title = `the robot's opening pose (${robot.opening_source})`;
  // position only by default when the arm cannot set every task-space row at once (planar2, a 5-DoF arm)
  $("position-only").checked = robot.task_rows.length < robot.task_space.length;
  state.ik.last = null;
  $("ik-status").textContent = "";
  $("meshes").disabled = !hasMeshes(robot); // only the curated built-in URDF arms have meshes to draw
  $("avoid-collisions").disabled = !hasCollisions(robot);
  $("collision-geometry").disabled = !hasCollisionGeometry(robot);
  buildSliders();
  buildNamedPoses();
  buildRows();
  gizmoAxes();
  buildMapSelectors();
  clearMap();
  // the view: sizes from how far the frames reach at the opening pose, then meshes or capsules
  view.clearRobot();
  view.showGhost(false);
  const fk = await api(`/robots/${encodeURIComponent(id)}/fk`, { q: state.q, frames: "all" });
  if (selection !== state.selection) return;
  const origins = Object.values(fk.poses).map((p) => [p.matrix[0][3], p.matrix[1][3], p.matrix[2][3]]);
  const extent = Math.max(0.3, ...origins.map((p) => Math.hypot(...p)));
  const planar = !robot.task_space.includes("vz") && !robot.task_space.includes("wx") && !robot.task_space.includes("wy");
  view.frame(extent, planar);
  if (hasMeshes(robot) && $("meshes").checked) {
    await view.loadUrdf(id, () => { document.body.dataset.meshes = String(view.meshCount); });
  } else {
    view.buildCapsules(robot.frame_parents, robot.tip_frame, extent);
  }
  if (selection !== state.selection) return;
  document.body.dataset.robot = robot.id; // ready: sliders belong to this robot
  schedule(0);
  showCollisionGeometry().catch((err) => showError($("collision-status"), err));
}

const hasCollisionGeometry = (robot) => Boolean(robot.collision && robot.collision.geometries);

// The toggle "collision geometry": the robot's collision shapes, fetched once per robot choice, shown or hidden.
async function showCollisionGeometry() {
  const robot = state.robot, selection = state.selection;
  const wanted = () => $("collision-geometry").checked && hasCollisionGeometry(robot);
  if (wanted() && state.collisionGeometry !== selection) {
    state.collisionGeometry = selection; // asked for once per robot choice, however often the box is ticked
    let answer;
    try {
      answer = await api(`/robots/${encodeURIComponent(robot.id)}/collision-geometry`);
    } catch (err) {
      if (state.collisionGeometry === selection) state.collisionGeometry = null; // ticking the box again asks again
      throw err;
    }
    if (selection !== state.selection) return;
    view.buildCollisionShapes(answer.shapes, () => {});
  }
  const on = wanted(); // the box as it is now, after the answer came
  view.showCollisionShapes(on);
  document.body.dataset.collisionGeometry = on ? "shown" : "hidden";
}

// ---------------------------------------------------------------- joints: slider + number box, limits shown
const unitOf = (joint) => (joint.type === "prismatic" ? [1, "m"] : $("degrees").checked ? [DEG, "°"] : [1, "rad"]);

function buildSliders() {
  const box = $("joints");
  box.replaceChildren();
  state.robot.joints.forEach((j, k) => {
    const [lo, hi] = limits(j);
    const slider = el("input", { type: "range", min: lo, max: hi, step: "any", value: state.q[k] });
    slider.dataset.joint = String(k);
    slider.setAttribute("aria-label", j.name);
    const number = el("input", { type: "number", className: "value" });
    number.setAttribute("aria-label", `${j.name} value`);
    const unit = el("span", { className: "unit" });
    const range = el("span", { className: "limits" });
    slider.addEventListener("input", () => {
      state.q[k] = Number(slider.value);
      view.showGhost(false);
      showValue(k);
      schedule();
    });
    number.addEventListener("change", () => {
      const [f] = unitOf(j);
      const v = Number(number.value) / f;
      if (!Number.isFinite(v)) return showValue(k);
      state.q[k] = Math.min(hi, Math.max(lo, v));
      slider.value = state.q[k];
      showValue(k);
      schedule(0);
    });
    const name = el("span", { className: "name", title: `${j.name} (${j.type})` }, j.name);
    box.append(el("div", { className: "joint" }, name, slider, number, unit, range));
    showValue(k);
  });
}

function showValue(k) {
  const j = state.robot.joints[k];
  const row = $("joints").children[k];
  const [f, u] = unitOf(j);
  const digits = u === "°" ? 1 : 3;
  const number = row.querySelector("input.value");
  number.step = u === "°" ? "0.1" : "0.001";
  if (document.activeElement !== number) number.value = (state.q[k] * f).toFixed(digits);
  row.querySelector(".unit").textContent = u;
  const [lo, hi] = limits(j);
  row.querySelector(".limits").textContent = j.type === "continuous"
    ? `continuous (slider ±${(Math.PI * f).toFixed(digits - 1 < 0 ? 0 : digits - 1)} ${u})`
    : j.lower === null ? `no limit (slider ±${(hi * f).toFixed(digits)} ${u})`
    : `${(lo * f).toFixed(digits)} … ${(hi * f).toFixed(digits)} ${u}`;
}

// the SRDF's named poses, a button each: the joints a pose names take its values, the others keep theirs
function buildNamedPoses() {
  const box = $("named-poses");
  box.replaceChildren();
  for (const [name, values] of Object.entries(state.robot.named_poses || {})) {
    if (!state.robot.joints.some((j) => j.name in values)) continue;
    const button = document.createElement("button");
    button.textContent = name;
    button.dataset.pose = name;
    button.addEventListener("click", () => setQ(state.robot.joints.map((j, k) => (j.name in values ? values[j.name] : state.q[k]))));
    box.append(button);
  }
}

function setQ(q) {
  state.q = q.slice();
  view.showGhost(false);
  [...$("joints").querySelectorAll("input[type=range]")].forEach((input, k) => {
    input.value = state.q[k];
    showValue(k);
  });
  schedule(0);
}

// ---------------------------------------------------------------- rows of J to analyse
function buildRows() {
  const box = $("rows");
  box.replaceChildren(...ROWS.map((row) => {
    const moves = state.robot.task_space.includes(row);
    const input = el("input", { type: "checkbox", value: row, checked: state.rows.includes(row), disabled: !moves });
    input.addEventListener("change", () => {
      state.rows = ROWS.filter((r) => box.querySelector(`input[value=${r}]`).checked);
      state.map = null;
      clearMap();
      schedule(0);
    });
    const title = moves ? ROW_TITLES[row] : `${ROW_TITLES[row]}: this arm cannot move its tip this way`;
    return el("label", { title, className: moves ? "" : "off" }, input, row);
  }));
}

function rowsNote() {
  const n = state.robot.dof, m = state.rows.length;
  const space = state.robot.task_space.join(", ");
  if (!m) return "Select at least one row.";
  if (m > n) return `${m} rows but ${n} joints: J·Jᵀ is singular, so w = 0 whatever q is; select at most ${n} rows (task space: ${space}).`;
  return `Analysing ${state.rows.join(", ")} (task space: ${space}).`;
}

// ---------------------------------------------------------------- live update (debounced, latest wins)
function schedule(delay = 60) {
  clearTimeout(state.timer);
  state.timer = setTimeout(update, delay);
}

const wrenchValues = () => [...$("wrench").querySelectorAll("input")].map((i) => Number(i.value) || 0);
const translationRows = () => state.rows.filter((r) => r[0] === "v");

async function update() {
  if (!state.robot || document.body.dataset.robot !== state.robot.id) return;
  const seq = ++state.seq;
  const id = encodeURIComponent(state.robot.id);
  const q = state.q.slice(), rows = state.rows.slice(), trans = translationRows();
  const reference = $("reference").value;
  try {
    const [fk, jac, cond, ell, tq, hits] = await Promise.all([
      api(`/robots/${id}/fk`, { q, frames: "all" }),
      api(`/robots/${id}/jacobian`, { q, reference }),
      rows.length ? api(`/robots/${id}/conditioning`, { q, rows, gradient: !state.mapPicked }) : null,
      trans.length ? api(`/robots/${id}/conditioning`, { q, rows: trans, gradient: false }) : null,
      api(`/robots/${id}/torques`, { q, wrench: wrenchValues(), gravity: $("gravity").checked && state.robot.has_inertia }),
      hasCollisions(state.robot) ? api(`/robots/${id}/collisions`, { q, distance: true }) : null,
    ]);
    if (seq !== state.seq) return; // a newer configuration is on its way
    state.poses = Object.fromEntries(Object.entries(fk.poses).map(([k, p]) => [k, p.matrix]));
    view.setPoses(state.poses, state.robot.tip_frame);
    showCollisions(hits);
    showEllipsoid(trans, ell);
    showPose(jac.pose);
    showJacobian(jac, q);
    showConditioning(cond, rows);
    if (cond && !state.mapPicked) pickMapPair(cond.manipulability_gradient);
    showTorques(tq);
    if (state.map) redrawMap();
    document.body.dataset.updated = String(seq);
  } catch (err) {
    if (seq === state.seq) showError($("conditioning"), err);
  }
}

const hasCollisions = (robot) => Boolean(robot.collision && robot.collision.pairs);

// The links in collision drawn red, and the closest pair with its distance.
function showCollisions(hits) {
  const status = $("collision-status");
  if (!hits) {
    view.setColliding(new Set());
    status.textContent = state.robot.collision && state.robot.collision.geometries ? "collisions: no self-collision pairs to check" : "";
    return;
  }
  view.setColliding(new Set(hits.pairs.flatMap((p) => [p.a, p.b])));
  const closest = hits.closest ? `closest ${hits.closest.a} – ${hits.closest.b} at ${(hits.min_distance * 1000).toFixed(1)} mm` : "";
  status.textContent = hits.in_collision
    ? `in collision: ${hits.pairs.map((p) => `${p.a} – ${p.b}`).join(", ")}`
    : `collision-free (${state.robot.collision.pairs} pairs checked)${closest ? `; ${closest}` : ""}`;
  status.dataset.inCollision = String(hits.in_collision);
}

// A table row: a heading cell, then one cell per number.
const numberRow = (head, xs, d) => el("tr", {}, el("th", {}, head), ...xs.map((x) => el("td", {}, fmt(x, d))));

// The tip pose, a column per quantity and a row per component (x, y, z, w: roll, pitch and yaw turn about x, y and z),
// so the quaternion's four values stay inside the table and it fits a narrow side panel.
function showPose(pose) {
  const deg = $("degrees").checked;
  const columns = [[pose.translation, 4], [deg ? pose.rpy.map((a) => a * DEG) : pose.rpy, deg ? 2 : 4], [pose.quaternion, 4]];
  const head = ["xyz (m)", deg ? "rpy (°)" : "rpy (rad)", "quat xyzw"];
  $("pose").replaceChildren(
    el("tr", {}, el("th"), ...head.map((h) => el("th", {}, h))),
    ...["x", "y", "z", "w"].map((c, i) => el("tr", {}, el("th", {}, c), ...columns.map(([xs, d]) => el("td", {}, i < xs.length ? fmt(xs[i], d) : "")))),
  );
}

function showJacobian(jac, q) {
  const head = el("tr", {}, el("th"), ...jac.joint_names.map((n) => el("th", { title: n }, n)));
  $("jacobian").replaceChildren(head, ...jac.jacobian.map((row, i) => numberRow(jac.rows[i], row)));
  $("jacobian").dataset.q = JSON.stringify(q); // the configuration these numbers belong to
  $("jacobian").dataset.reference = jac.reference;
}

function showConditioning(c, rows) {
  $("rows-note").textContent = rowsNote();
  const warn = $("warning");
  const tooMany = rows.length > state.robot.dof;
  warn.hidden = true;
  if (!c) {
    $("conditioning").replaceChildren();
    $("singular-bars").replaceChildren();
    return;
  }
  if (c.is_singular && !tooMany) {
    warn.hidden = false;
    warn.className = "warning";
    warn.textContent = `Singular configuration: rank ${c.rank} of ${c.singular_values.length} (rows ${rows.join(", ")}); some tip motions are impossible here.`;
  } else if (!tooMany && c.inverse_condition < NEAR_SINGULAR) {
    warn.hidden = false;
    warn.className = "warning near";
    warn.textContent = `Near a singularity: condition number ${fmt(c.condition_number, 1)} (rows ${rows.join(", ")}).`;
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

function showEllipsoid(rows, ell) {
  const kind = $("ellipsoid-kind").value;
  const force = kind === "force";
  state.ellipsoid = view.setEllipsoid(kind === "none" ? [] : rows, ell && ell.ellipsoid, force);
  const legend = $("ellipsoid-legend");
  if (state.ellipsoid.kind === "none") {
    legend.textContent = kind === "none" ? "ellipsoid: none (the menu above draws the velocity or force ellipsoid at the tip)"
      : !rows.length ? "" : "no ellipsoid: the translation rows have no extent here";
    return;
  }
  const radii = state.ellipsoid.radii.map((r) => r.toPrecision(3)).join(", ");
  legend.textContent = force
    ? `force ellipsoid (${rows.join(", ")}): semi-axes ${radii} N per N·m of joint torque, drawn ×${state.ellipsoid.scale.toPrecision(2)}`
    : `velocity ellipsoid (${rows.join(", ")}): semi-axes ${radii} m/s per rad/s, drawn ×${state.ellipsoid.scale.toPrecision(2)}`;
}

function showTorques(t) {
  $("torques").replaceChildren(...t.joint_names.map((n, k) => el("tr", {},
    el("th", {}, n), el("td", {}, fmt(t.tau[k])),
    el("td", { className: "unit" }, state.robot.joints[k].type === "prismatic" ? "N" : "N·m"))));
}

// ---------------------------------------------------------------- drag the tool: /ik with seed = the current q
function ikAxes() {
  const rows = state.robot.task_rows.length ? state.robot.task_rows : ROWS;
  let axes = ROWS.map((r) => rows.includes(r));
  if ($("position-only").checked && axes.slice(0, 3).some(Boolean)) axes = axes.map((a, i) => a && i < 3);
  return axes;
}

function gizmoAxes() {
  view.setGizmoAxes(ikAxes(), $("gizmo-mode").value);
}

function onGizmoMove() {
  state.ik.pending = view.targetPose();
  pumpIk();
}

// One request in flight; while it runs the newest target waits, and older ones are dropped.
async function pumpIk() {
  const ik = state.ik;
  if (ik.busy || !ik.pending || !state.robot) return;
  const target = ik.pending, robot = state.robot;
  ik.pending = null;
  ik.busy = true;
  try {
    const avoid = $("avoid-collisions").checked && hasCollisions(robot);
    const res = await api(`/robots/${encodeURIComponent(robot.id)}/ik`, {
      target, seed: state.q, axes: ikAxes(), restarts: avoid ? 3 : 0, max_iterations: 60, ...(avoid ? { avoid_collisions: true } : {}),
    });
    if (robot !== state.robot) return;
    ik.last = { target, success: res.success, reason: res.reason, q: res.q };
    if (res.success) {
      view.showGhost(false);
      $("ik-status").textContent = `IK: reached in ${res.iterations} steps (position error ${(res.position_error * 1000).toFixed(3)} mm)`;
      setQ(res.q);
    } else {
      view.showGhost(true);
      $("ik-status").textContent = `IK: this target cannot be reached — ${res.reason}`;
    }
  } catch (err) {
    $("ik-status").textContent = `IK: ${err.message}`;
  } finally {
    ik.busy = false;
    ik.count += 1;
    document.body.dataset.ik = String(ik.count);
    if (ik.pending) pumpIk();
  }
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

// The map's default joints: the two whose motion changes w the most at the current q (the largest |∂w/∂qᵢ| of
// /conditioning's gradient), in joint order; they follow q until the person picks a pair.
function pickMapPair(gradient) {
  const pair = gradient.map((g, k) => [Math.abs(g), k]).sort((a, b) => b[0] - a[0] || a[1] - b[1])
    .slice(0, 2).map(([, k]) => k).sort((a, b) => a - b);
  $("map-x").value = String(pair[0]);
  $("map-y").value = String(pair[pair.length - 1]);
}

async function computeMap() {
  const jx = Number($("map-x").value), jy = Number($("map-y").value);
  if (!state.rows.length) throw new Error("select at least one row of J");
  const [x0, x1] = limits(state.robot.joints[jx]), [y0, y1] = limits(state.robot.joints[jy]);
  const xs = [...Array(GRID).keys()].map((i) => x0 + ((x1 - x0) * i) / (GRID - 1));
  const ys = [...Array(GRID).keys()].map((i) => y0 + ((y1 - y0) * i) / (GRID - 1));
  const qs = [];
  for (const y of ys) for (const x of xs) {
    const q = state.q.slice();
    q[jx] = x;
    q[jy] = y;
    qs.push(q);
  }
  $("map-legend").textContent = "computing…";
  const rows = state.rows.slice();
  const res = await api(`/robots/${encodeURIComponent(state.robot.id)}/conditioning`, { qs, rows, gradient: false });
  state.map = { xs, ys, w: res.manipulability, jx, jy, rows };
  redrawMap();
}

function redrawMap() {
  const m = state.map, joints = state.robot.joints;
  const wmax = drawMap($("map"), m, (k) => unitOf(joints[k]), state.q, joints.map((j) => j.name));
  const where = `x: ${joints[m.jx].name}, y: ${joints[m.jy].name}; rows ${m.rows.join(", ")}`;
  let text;
  if (wmax > 1e-9) text = `${where}; colour √(w / ${wmax.toPrecision(3)}), dark = near singular; ○ = current q`;
  else if (m.rows.length > state.robot.dof) text = `${where}: w = 0 by definition (${m.rows.length} rows, ${state.robot.dof} joints); select fewer rows`;
  else text = `${where}: w = 0 over the whole slice: the other joints hold the arm at a singularity whatever these two do`;
  $("map-legend").textContent = text;
}

// ---------------------------------------------------------------- a read-only hook for tests (numbers, no handles)
function debugHook() {
  const hook = {
    meshes: () => view.meshCount,
    meshFiles: () => view.meshFiles,
    meshesPending: () => view.meshPending,
    meshErrors: () => view.meshErrors.slice(),
    tipMatrix: () => View.rowMajor(view.tip),
    linkMatrix: (name) => (view.links.has(name) ? View.rowMajor(view.links.get(name)) : null),
    target: () => view.targetPose(),
    toClient: (p) => view.toClient(p),
    q: () => state.q.slice(),
    rows: () => state.rows.slice(),
    ellipsoid: () => ({ kind: state.ellipsoid.kind, radii: state.ellipsoid.radii.slice() }),
    camera: () => ({ position: view.camera.position.toArray(), fov: view.camera.fov, zoom: view.camera.zoom, gizmoSize: view.gizmo.size }),
    gizmoAxis: () => view.gizmo.axis,
    ik: () => (state.ik.last ? { ...state.ik.last } : null),
    ikIdle: () => !state.ik.busy && !state.ik.pending,
    ghost: () => view.ghost.visible,
    dragging: () => view.dragging,
    colliding: () => [...(view.colliding || [])].sort(),
    collisionShapes: () => view.collisionShapes.map((g) => ({ link: g.userData.link, visible: g.visible, matrix: View.rowMajor(g), parts: g.children.length })),
    collisionMeshFiles: () => view.collisionMeshFiles,
  };
  Object.defineProperty(window, "kinserveDebug", { value: Object.freeze(hook), writable: false, configurable: false });
}

// ---------------------------------------------------------------- wiring
function setup() {
  view = new View($("view"));
  view.gizmo.addEventListener("objectChange", onGizmoMove);
  $("wrench").replaceChildren(...WRENCH.map(([n, unit], i) => {
    const input = el("input", { type: "number", step: "any", value: i === 2 ? "-10" : "0" });
    input.setAttribute("aria-label", `${n} (${unit})`);
    return el("label", {}, n, input, el("span", { className: "unit" }, unit));
  }));
  $("wrench").addEventListener("input", () => schedule());
  $("gravity").addEventListener("change", () => schedule(0));
  $("reference").addEventListener("change", () => schedule(0));
  $("ellipsoid-kind").addEventListener("change", () => schedule(0));
  $("gizmo-mode").addEventListener("change", gizmoAxes);
  $("position-only").addEventListener("change", gizmoAxes);
  $("degrees").addEventListener("change", () => {
    state.robot.joints.forEach((_, k) => showValue(k));
    if (state.map) redrawMap();
    schedule(0);
  });
  $("collision-geometry").addEventListener("change", () => showCollisionGeometry().catch((err) => showError($("collision-status"), err)));
  $("meshes").addEventListener("change", () => selectRobot(state.robot.id).catch((err) => showError($("conditioning"), err)));
  $("opening").addEventListener("click", () => setQ(state.robot.opening_q));
  $("zero").addEventListener("click", () => setQ(state.robot.joints.map((j) => { const [lo, hi] = limits(j); return Math.min(hi, Math.max(lo, 0)); })));
  $("random").addEventListener("click", () => setQ(state.robot.joints.map((j) => { const [lo, hi] = limits(j); return lo + Math.random() * (hi - lo); })));
  $("robot").addEventListener("change", (e) => selectRobot(e.target.value).catch((err) => showError($("conditioning"), err)));
  for (const id of ["map-x", "map-y"]) $(id).addEventListener("change", () => { state.mapPicked = true; });
  $("map-draw").addEventListener("click", () => computeMap().catch((err) => { $("map-legend").textContent = err.message; }));
  const load = async (body) => {
    try {
      const data = await api(body instanceof FormData ? "/robots/upload" : "/robots", body);
      $("load-status").textContent = `loaded ${data.name} as ${data.id}`;
      await listRobots(data.id);
      await selectRobot(data.id);
      $("load").open = false; // loaded: the popover gets out of the view's way (a failure keeps it open, with the error)
    } catch (err) {
      showError($("load-status"), err);
    }
  };
  $("urdf-file").addEventListener("change", (e) => {
    const f = e.target.files[0];
    if (!f) return;
    const form = new FormData();
    form.append("file", f);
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
  debugHook();
}

(async () => {
  setup();
  const params = new URLSearchParams(window.location.search); // /?robot=panda opens the panda; &meshes=0 without meshes
  if (params.get("meshes") === "0") $("meshes").checked = false;
  await listRobots(params.get("robot"));
  await selectRobot($("robot").value);
})().catch((err) => showError($("conditioning"), err));
