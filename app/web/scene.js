// The 3D view (three.js): the robot as it looks, the grid, the world and tip axes, the tip's manipulability
// ellipsoid and a transform gizmo at the tip. World frame z-up, metres. Every pose drawn is the service's
// (/fk), so what the view shows is what the numbers say: the URDF's meshes ride on the link frames /fk gives.
import * as THREE from "./vendor/three/build/three.module.js";
import { OrbitControls } from "./vendor/three/addons/controls/OrbitControls.js";
import { TransformControls } from "./vendor/three/addons/controls/TransformControls.js";
import { ColladaLoader } from "./vendor/three/addons/loaders/ColladaLoader.js";
import { STLLoader } from "./vendor/three/addons/loaders/STLLoader.js";
import URDFLoader from "./vendor/urdf-loader/URDFLoader.js";
import { file } from "./api.js";

const ROWS = ["vx", "vy", "vz"];
const INK = 0x3b4656;
const PICK_RADIUS = 12; // px: a press this close to a gizmo handle picks it
// where a press that misses every handle looks for one, nearest first: rings at ⅓, ⅔ and all of PICK_RADIUS, 8 points each
const NEAR = [1, 2, 3].flatMap((i) => [...Array(8).keys()].map((k) => [Math.cos(k * Math.PI / 4), Math.sin(k * Math.PI / 4)].map((c) => (c * i * PICK_RADIUS) / 3)));

// A row-major 4×4 (the service's pose matrix) as a three.js Matrix4 (Matrix4.set takes row-major arguments).
const matrix4 = (T) => new THREE.Matrix4().set(...T[0], ...T[1], ...T[2], ...T[3]);

export class View {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf4f6f9);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 100);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(1.6, -2.0, 1.3);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8d96a3, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(2, -3, 5);
    this.scene.add(sun);

    this.orbit = new OrbitControls(this.camera, canvas);
    this.orbit.addEventListener("change", () => this.render());
    this.grid = null;
    this.worldAxes = new THREE.AxesHelper(1);
    this.scene.add(this.worldAxes);

    this.tip = new THREE.Group(); // exactly the tip frame's pose (the test reads it back); its axes are a child
    this.tip.matrixAutoUpdate = false;
    this.tipAxes = new THREE.AxesHelper(1);
    this.tip.add(this.tipAxes);
    this.scene.add(this.tip);

    this.robot = new THREE.Group(); // the current robot: meshes on link frames, or capsules and frames
    this.scene.add(this.robot);
    this.ellipsoid = new THREE.Group();
    this.scene.add(this.ellipsoid);

    this.target = new THREE.Object3D(); // what the gizmo moves
    this.scene.add(this.target);
    this.ghost = new THREE.Group(); // an unreachable target
    this.collidingMaterial = new THREE.MeshStandardMaterial({ color: 0xd0342c, roughness: 0.5, emissive: 0x5a0c08 });
    // the collision shapes (GET …/collision-geometry): translucent, drawn over the visual model
    this.collisionMaterial = new THREE.MeshStandardMaterial({
      color: 0x2ecc71, emissive: 0x1e7a43, roughness: 0.6, transparent: true, opacity: 0.45, depthWrite: false, side: THREE.DoubleSide,
    });
    this.collisionShapes = []; // one group per shape, on its link's group at the shape's placement
    this.collisionShown = false;
    this.collisionMeshFiles = 0; // collision mesh files loaded
    const ghostMaterial = new THREE.MeshBasicMaterial({ color: 0xd0342c, transparent: true, opacity: 0.45, depthWrite: false });
    this.ghostBall = new THREE.Mesh(new THREE.SphereGeometry(1, 20, 12), ghostMaterial);
    this.ghostAxes = new THREE.AxesHelper(1);
    this.ghost.add(this.ghostBall, this.ghostAxes);
    this.ghost.visible = false;
    this.scene.add(this.ghost);

    this.gizmo = new TransformControls(this.camera, canvas);
    this.gizmo.setSpace("world");
    this.gizmo.setSize(0.8);
    this.gizmo.attach(this.target);
    this.scene.add(this.gizmo.getHelper());
    this.gizmo.addEventListener("dragging-changed", (e) => {
      this.orbit.enabled = !e.value;
      this.dragging = e.value;
    });
    this.gizmo.addEventListener("change", () => this.render());
    this.dragging = false;
    // A larger pick radius: a pointer that misses every handle takes one within PICK_RADIUS px (the nearest ring
    // first), which lights up as under the pointer; a press there drags it instead of orbiting the camera.
    const hover = this.gizmo.pointerHover.bind(this.gizmo);
    this.gizmo.pointerHover = (pointer) => {
      hover(pointer);
      if (this.gizmo.axis !== null || !pointer) return;
      const r = canvas.getBoundingClientRect();
      for (const [dx, dy] of NEAR) {
        hover({ ...pointer, x: pointer.x + (2 * dx) / r.width, y: pointer.y + (2 * dy) / r.height });
        if (this.gizmo.axis !== null) return;
      }
    };

    this.links = new Map(); // frame name → Group placed at that frame's /fk pose
    this.capsules = []; // [parent frame, child frame, mesh]
    this.meshCount = 0; // loaded mesh objects of the current robot
    this.meshFiles = 0; // mesh files they came from
    this.meshPending = 0;
    this.meshErrors = [];
    this.extent = 1;
    this.generation = 0; // bumped per robot: late mesh loads of an earlier robot are dropped
    this.frameRequested = false;
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  resize() {
    const w = Math.max(1, this.canvas.clientWidth), h = Math.max(1, this.canvas.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  render() {
    if (this.frameRequested) return;
    this.frameRequested = true;
    requestAnimationFrame(() => {
      this.frameRequested = false;
      this.renderer.render(this.scene, this.camera);
    });
  }

  // ---------------------------------------------------------------- the robot
  clearRobot() {
    this.generation += 1;
    this.robot.traverse((o) => { if (o.geometry) o.geometry.dispose(); });
    this.robot.clear();
    this.links.clear();
    this.poses = null;
    this.capsules = [];
    this.collisionShapes = [];
    this.collisionMeshFiles = 0;
    this.meshCount = 0;
    this.meshFiles = 0;
    this.meshPending = 0;
    this.meshErrors = [];
  }

  linkGroup(name) {
    let g = this.links.get(name);
    if (!g) {
      g = new THREE.Group();
      g.matrixAutoUpdate = false;
      g.name = name;
      const T = this.poses && this.poses[name]; // a group made after the last poses came: placed at once
      if (T) g.matrix.copy(matrix4(T));
      this.links.set(name, g);
      this.robot.add(g);
    }
    return g;
  }

  // A built-in URDF robot: urdf-loader parses the URDF and loads each <visual> mesh (through the service's mesh
  // route, with the page's token); each link's visuals then hang on a group placed at that link's /fk pose.
  async loadUrdf(robotId, onMesh) {
    const generation = this.generation;
    const base = `/robots/${encodeURIComponent(robotId)}`;
    const text = await file(`${base}/urdf`);
    if (generation !== this.generation) return;
    const loader = new URDFLoader();
    loader.packages = `${base}/meshes`; // package://pkg/path → /robots/{id}/meshes/pkg/path
    loader.workingPath = `${base}/meshes/`; // an uploaded package's relative path → /robots/{id}/meshes/path
    loader.loadMeshCb = (path, manager, material, done) => {
      this.loadMesh(path, material, generation, onMesh, done);
    };
    const model = loader.parse(text);
    for (const [name, link] of Object.entries(model.links)) {
      const visuals = link.children.filter((c) => c.isURDFVisual);
      if (visuals.length) this.linkGroup(name).add(...visuals);
    }
  }

  // One mesh file (STL, or COLLADA with its own materials) from the service, handed to done(object) — or
  // done(null, error) — unless the robot changed meanwhile. A collision mesh takes `material` whatever its file says,
  // and is counted apart from the visual meshes.
  loadMesh(path, material, generation, onMesh, done, collision = false) {
    this.meshPending += 1;
    const binary = /\.stl$/i.test(path);
    file(path, binary ? "bytes" : "text").then((data) => {
      if (generation !== this.generation) return;
      const object = binary ? new THREE.Mesh(new STLLoader().parse(data), material) : new ColladaLoader().parse(data, "").scene;
      object.traverse((o) => {
        if (!o.isMesh) return;
        if (!collision) {
          this.meshCount += 1;
          return;
        }
        o.material = material;
        o.geometry.computeVertexNormals(); // collision STLs often carry zero normals, which light as black
      });
      if (collision) this.collisionMeshFiles += 1;
      else this.meshFiles += 1;
      done(object);
    }).catch((err) => {
      this.meshErrors.push(String(err.message || err));
      done(null, err);
    }).finally(() => {
      this.meshPending -= 1;
      onMesh();
      this.render();
    });
  }

  // The collision shapes of GET /robots/{id}/collision-geometry, each on its link's group at its placement:
  // boxes, spheres, cylinders and capsules built here (three.js's cylinders and capsules run along y: turned onto
  // z), meshes loaded from the service's mesh route at their scale.
  buildCollisionShapes(shapes, onMesh) {
    const generation = this.generation;
    for (const shape of shapes) {
      const holder = new THREE.Group();
      holder.matrixAutoUpdate = false;
      holder.matrix.copy(matrix4(shape.placement.matrix));
      holder.visible = this.collisionShown;
      holder.userData.link = shape.link;
      this.linkGroup(shape.link).add(holder);
      this.collisionShapes.push(holder);
      const add = (object) => {
        object.traverse((o) => { o.userData.collision = true; });
        holder.add(object);
      };
      const [a, b, c] = shape.size || [];
      let geometry = null;
      if (shape.kind === "box") geometry = new THREE.BoxGeometry(a, b, c);
      else if (shape.kind === "sphere") geometry = new THREE.SphereGeometry(a, 24, 16);
      else if (shape.kind === "cylinder") geometry = new THREE.CylinderGeometry(a, a, b, 24).rotateX(Math.PI / 2);
      else if (shape.kind === "capsule") geometry = new THREE.CapsuleGeometry(a, b, 6, 20).rotateX(Math.PI / 2);
      if (geometry) {
        add(new THREE.Mesh(geometry, this.collisionMaterial));
      } else if (shape.mesh && shape.mesh.url) {
        this.loadMesh(shape.mesh.url, this.collisionMaterial, generation, onMesh, (object) => {
          if (!object) return;
          object.scale.multiply(new THREE.Vector3(...shape.mesh.scale));
          add(object);
        }, true);
      }
    }
    this.render();
  }

  showCollisionShapes(visible) {
    this.collisionShown = visible;
    for (const holder of this.collisionShapes) holder.visible = visible;
    this.render();
  }

  // A DH table or an uploaded URDF: a capsule from each frame to its parent frame, a ball and small axes at each
  // frame (the link frames; the tip's axes are drawn bigger).
  buildCapsules(frameParents, tipName, extent) {
    const radius = 0.025 * extent;
    const material = new THREE.MeshStandardMaterial({ color: 0x8b97a8, roughness: 0.6, metalness: 0.1 });
    const cylinder = new THREE.CylinderGeometry(radius, radius, 1, 20, 1, true);
    const ball = new THREE.SphereGeometry(radius * 1.25, 20, 12);
    const joint = new THREE.MeshStandardMaterial({ color: INK, roughness: 0.5 });
    for (const [child, parent] of Object.entries(frameParents)) {
      const g = this.linkGroup(child);
      g.add(new THREE.Mesh(ball, joint));
      if (child !== tipName) g.add(new THREE.AxesHelper(0.1 * extent));
      if (!parent) continue;
      const mesh = new THREE.Mesh(cylinder, material);
      mesh.matrixAutoUpdate = false;
      this.robot.add(mesh);
      this.capsules.push([parent, child, mesh]);
    }
  }

  // Draw the links of `names` (a Set of link names, from /collisions) red, every other link as it was.
  setColliding(names) {
    this.colliding = names;
    for (const [name, g] of this.links) {
      const hit = names.has(name);
      g.traverse((o) => {
        if (!o.isMesh || o.userData.ghost || o.userData.collision) return;
        if (hit && !o.userData.material) { o.userData.material = o.material; o.material = this.collidingMaterial; }
        if (!hit && o.userData.material) { o.material = o.userData.material; delete o.userData.material; }
      });
    }
    for (const [, child, mesh] of this.capsules) {
      const hit = names.has(child);
      if (hit && !mesh.userData.material) { mesh.userData.material = mesh.material; mesh.material = this.collidingMaterial; }
      if (!hit && mesh.userData.material) { mesh.material = mesh.userData.material; delete mesh.userData.material; }
    }
    this.render();
  }

  // Place every link group and capsule at the frames' world poses (name → row-major 4×4, from /fk).
  setPoses(poses, tipName) {
    this.poses = poses;
    for (const [name, g] of this.links) {
      const T = poses[name];
      g.visible = Boolean(T);
      if (T) g.matrix.copy(matrix4(T));
    }
    const up = new THREE.Vector3(0, 1, 0), a = new THREE.Vector3(), b = new THREE.Vector3(), q = new THREE.Quaternion();
    for (const [parent, child, mesh] of this.capsules) {
      const P = poses[parent], C = poses[child];
      if (!P || !C) { mesh.visible = false; continue; }
      a.set(P[0][3], P[1][3], P[2][3]);
      b.set(C[0][3], C[1][3], C[2][3]);
      const length = a.distanceTo(b);
      mesh.visible = length > 1e-6;
      if (!mesh.visible) continue;
      q.setFromUnitVectors(up, b.clone().sub(a).normalize());
      mesh.matrix.compose(a.clone().add(b).multiplyScalar(0.5), q, new THREE.Vector3(1, length, 1));
    }
    this.tip.matrix.copy(matrix4(poses[tipName]));
    this.tip.updateMatrixWorld(true);
    if (!this.dragging) this.snapTarget();
    this.render();
  }

  snapTarget() {
    this.tip.matrix.decompose(this.target.position, this.target.quaternion, new THREE.Vector3());
  }

  // Sizes (axes, grid, gizmo) and the camera, from how far the robot reaches (m).
  frame(extent, planar) {
    this.extent = extent;
    if (this.grid) this.scene.remove(this.grid);
    const size = Math.max(1, Math.ceil(2.4 * extent * 2) / 2);
    this.grid = new THREE.GridHelper(size, Math.round(size / (size > 3 ? 0.5 : 0.1)), 0xb8c0cc, 0xdde2e8);
    this.grid.rotation.x = Math.PI / 2; // GridHelper lies in xz; the world is z-up
    this.scene.add(this.grid);
    this.worldAxes.scale.setScalar(0.3 * extent);
    this.tipAxes.scale.setScalar(0.18 * extent);
    this.ghostAxes.scale.setScalar(0.12 * extent);
    this.ghostBall.scale.setScalar(0.03 * extent);
    const d = (planar ? 2.4 : 2.0) * extent;
    const dir = planar ? new THREE.Vector3(0, -0.45, 1) : new THREE.Vector3(1, -1.25, 0.75); // planar: from above, x to the right
    this.orbit.target.set(0, 0, planar ? 0 : 0.3 * extent);
    this.camera.position.copy(this.orbit.target).addScaledVector(dir.normalize(), d);
    this.camera.near = extent / 200;
    this.camera.far = extent * 60;
    this.camera.updateProjectionMatrix();
    this.orbit.update();
    this.render();
  }

  // ---------------------------------------------------------------- the ellipsoid at the tip
  // `rows`: the translation rows analysed (some of vx, vy, vz); `radii`/`axes`: /conditioning's ellipsoid
  // (axes in the space of those rows); force: radii 1/σ. Drawn at a scale that makes the largest 0.3·extent.
  setEllipsoid(rows, ellipsoid, force) {
    this.ellipsoid.traverse((o) => { // rebuilt on every update: free the previous one's GPU buffers
      if (o.geometry) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
    this.ellipsoid.clear();
    const info = { kind: "none", radii: [] };
    if (!ellipsoid || !rows.length) return info;
    const k = ellipsoid.radii.length;
    let radii = ellipsoid.radii.slice();
    const axes = ellipsoid.axes.map((u) => {
      const v = new THREE.Vector3();
      rows.forEach((row, i) => v.setComponent(ROWS.indexOf(row), u[i]));
      return v;
    });
    if (force) radii = radii.map((r) => (r > 1e-9 ? 1 / r : 0));
    const drawable = radii.filter((r) => r > 0);
    if (!drawable.length) return info;
    const s = (0.3 * this.extent) / Math.max(...drawable);
    const colour = force ? 0xd9822b : 0x2a6df4;
    const surface = new THREE.MeshPhongMaterial({ color: colour, transparent: true, opacity: 0.22, depthWrite: false, side: THREE.DoubleSide });
    const lines = new THREE.LineBasicMaterial({ color: colour });
    const o = new THREE.Vector3().setFromMatrixPosition(this.tip.matrix);
    const ring = (a, ra, b, rb) => {
      const pts = [];
      for (let t = 0; t <= 64; t++) {
        const th = (2 * Math.PI * t) / 64;
        pts.push(o.clone().addScaledVector(a, Math.cos(th) * ra * s).addScaledVector(b, Math.sin(th) * rb * s));
      }
      this.ellipsoid.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(pts), lines));
    };
    if (k === 1 || drawable.length === 1) { // a segment along the one direction
      const a = axes[0], r = radii[0] * s;
      const pts = [o.clone().addScaledVector(a, -r), o.clone().addScaledVector(a, r)];
      this.ellipsoid.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(pts), lines));
      info.kind = "segment";
    } else if (k === 2) { // a planar arm: an ellipse in the plane of its two rows
      const n = new THREE.Vector3().crossVectors(axes[0], axes[1]).normalize();
      const disc = new THREE.Mesh(new THREE.CircleGeometry(1, 64), surface);
      disc.matrixAutoUpdate = false;
      disc.matrix.makeBasis(axes[0].clone().multiplyScalar(radii[0] * s), axes[1].clone().multiplyScalar(radii[1] * s), n).setPosition(o);
      this.ellipsoid.add(disc);
      ring(axes[0], radii[0], axes[1], radii[1]);
      info.kind = "ellipse";
    } else {
      const body = new THREE.Mesh(new THREE.SphereGeometry(1, 40, 20), surface);
      body.matrixAutoUpdate = false;
      body.matrix.makeBasis(...axes.map((a, i) => a.clone().multiplyScalar(Math.max(radii[i], 1e-6) * s))).setPosition(o);
      this.ellipsoid.add(body);
      for (const [i, j] of [[0, 1], [1, 2], [0, 2]]) ring(axes[i], radii[i], axes[j], radii[j]);
      info.kind = "ellipsoid";
    }
    info.radii = radii;
    info.scale = s;
    this.render();
    return info;
  }

  // ---------------------------------------------------------------- the gizmo's target
  // Show only the gizmo handles of the pose components IK solves for (axes: [x, y, z, rx, ry, rz]).
  setGizmoAxes(axes, mode) {
    const offset = mode === "rotate" ? 3 : 0;
    this.gizmo.setMode(mode);
    this.gizmo.showX = axes[offset];
    this.gizmo.showY = axes[offset + 1];
    this.gizmo.showZ = axes[offset + 2];
    this.render();
  }

  targetPose() {
    const p = this.target.position, q = this.target.quaternion;
    return { translation: [p.x, p.y, p.z], quaternion: [q.x, q.y, q.z, q.w] };
  }

  showGhost(visible) {
    this.ghost.visible = visible;
    if (visible) {
      this.ghost.position.copy(this.target.position);
      this.ghost.quaternion.copy(this.target.quaternion);
    }
    this.render();
  }

  // Where a world point lands on the page (CSS pixels), for tests and labels.
  toClient(p) {
    this.scene.updateMatrixWorld(true);
    const v = new THREE.Vector3(...p).project(this.camera);
    const r = this.canvas.getBoundingClientRect();
    return { x: r.left + ((v.x + 1) / 2) * r.width, y: r.top + ((1 - v.y) / 2) * r.height };
  }

  // The world matrix of an object, row-major 4×4.
  static rowMajor(object) {
    object.updateWorldMatrix(true, false);
    const e = object.matrixWorld.elements; // column-major
    return [0, 1, 2, 3].map((r) => [0, 1, 2, 3].map((c) => e[c * 4 + r]));
  }
}
