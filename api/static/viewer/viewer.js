// rworld viewer: the cell's frames as axis triads, objects and sensors as their boxes,
// the tree beside them, nominal poses overlaid in grey. Polls the world's revision
// and redraws when it changes. Coordinates are the service's: metres, z up.
import * as THREE from "three";
import { OrbitControls } from "/viewer/vendor/OrbitControls.js";

const API = "/api/v1";
const POLL_MS = 1000;
const $ = (id) => document.getElementById(id);

const state = { world: null, revision: null, nodes: [], selected: null };

// A service in token mode needs a reader token: open /viewer/#token=rwt_... once. The
// fragment never reaches a server or its logs; the token is kept for this tab only.
function apiToken() {
  const fromFragment = new URLSearchParams(location.hash.slice(1)).get("token");
  if (fromFragment) {
    sessionStorage.setItem("rworld-token", fromFragment);
    history.replaceState(null, "", location.pathname + location.search);
  }
  return sessionStorage.getItem("rworld-token");
}
const TOKEN = apiToken();

async function getJSON(path) {
  const headers = { accept: "application/json" };
  if (TOKEN) headers.authorization = `Bearer ${TOKEN}`;
  const response = await fetch(API + path, { headers });
  if (!response.ok) {
    const problem = await response.json().catch(() => ({}));
    const hint = response.status === 401 ? " (open /viewer/#token=<a reader token>)" : "";
    throw new Error((problem.detail || `${response.status} ${response.statusText}`) + hint);
  }
  return response.json();
}

// ---------------------------------------------------------------- 3D scene
let renderer = null;
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xfafbfc);
const camera = new THREE.PerspectiveCamera(45, 1, 0.001, 1000);
camera.up.set(0, 0, 1);
const current = new THREE.Group();
const nominal = new THREE.Group();
const probes = new THREE.Group();
scene.add(current, nominal, probes);
scene.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 2.2));
let controls = null;
let grid = null;

function setUpRenderer() {
  const canvas = $("canvas");
  try {
    renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  } catch (error) {
    renderer = null;
    $("no-webgl").hidden = false;
    $("no-webgl").textContent = "3D view unavailable (no WebGL); the tree still updates.";
    return;
  }
  renderer.setPixelRatio(window.devicePixelRatio);
  controls = new OrbitControls(camera, canvas);
  controls.addEventListener("change", render);
  window.addEventListener("resize", resize);
  resize();
}

function resize() {
  if (!renderer) return;
  const view = $("view");
  renderer.setSize(view.clientWidth, view.clientHeight, false);
  camera.aspect = view.clientWidth / Math.max(view.clientHeight, 1);
  camera.updateProjectionMatrix();
  render();
}

function render() {
  if (renderer) renderer.render(scene, camera);
}

function matrix4(rows) {
  const m = new THREE.Matrix4();
  m.set(...rows.flat()); // the service's matrices are row-major, as Matrix4.set expects
  return m;
}

function triad(size, opacity) {
  const colours = [0xd32f2f, 0x388e3c, 0x1976d2];
  const group = new THREE.Group();
  colours.forEach((colour, axis) => {
    const end = new THREE.Vector3();
    end.setComponent(axis, size);
    const geometry = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), end]);
    const material = new THREE.LineBasicMaterial({ color: opacity < 1 ? 0x9aa3b0 : colour,
                                                   transparent: opacity < 1, opacity });
    group.add(new THREE.Line(geometry, material));
  });
  return group;
}

function box(spec, colour, opacity) {
  const geometry = new THREE.BoxGeometry(...spec.size);
  const group = new THREE.Group();
  const solid = new THREE.Mesh(geometry, new THREE.MeshLambertMaterial({
    color: colour, transparent: true, opacity: 0.25 * opacity, depthWrite: false }));
  const edges = new THREE.LineSegments(new THREE.EdgesGeometry(geometry),
    new THREE.LineBasicMaterial({ color: colour, transparent: opacity < 1, opacity }));
  group.add(solid, edges);
  group.position.set(...(spec.center || [0, 0, 0]));
  return group;
}

function nominalWorldPoses(nodes) {
  const byName = new Map(nodes.map((n) => [n.name, n]));
  const poses = new Map();
  const pose = (name) => {
    if (name === "world") return new THREE.Matrix4();
    if (poses.has(name)) return poses.get(name);
    const node = byName.get(name);
    const m = pose(node.parent).clone().multiply(matrix4(node.nominal_pose.matrix));
    poses.set(name, m);
    return m;
  };
  nodes.forEach((n) => pose(n.name));
  return poses;
}

function sceneExtent(nodes) {
  const bounds = new THREE.Box3();
  nodes.forEach((n) => bounds.expandByPoint(new THREE.Vector3(...n.world_pose.position)));
  const size = bounds.isEmpty() ? 1 : Math.max(bounds.getSize(new THREE.Vector3()).length(), 0.2);
  return { bounds, size };
}

function clear(group) {
  while (group.children.length) {
    const child = group.children.pop();
    child.traverse((o) => { o.geometry?.dispose(); o.material?.dispose(); });
  }
}

function drawScene(nodes, reframe) {
  clear(current);
  clear(nominal);
  const { bounds, size } = sceneExtent(nodes);
  const axis = Math.max(size * 0.04, 0.02);
  const nominals = nominalWorldPoses(nodes);
  for (const node of nodes) {
    const world = matrix4(node.world_pose.matrix);
    const item = new THREE.Group();
    item.matrixAutoUpdate = false;
    item.matrix.copy(world);
    item.userData.name = node.name;
    if ($("show-axes").checked || node.kind === "frame") item.add(triad(axis, 1));
    const geometry = node.properties.bounding_box || node.properties.box;
    if (geometry) item.add(box(geometry, node.kind === "sensor" ? 0xea580c : 0x2563eb, 1));
    current.add(item);
    const designed = nominals.get(node.name);
    if ($("show-nominal").checked && !designed.equals(world)) {
      const ghost = new THREE.Group();
      ghost.matrixAutoUpdate = false;
      ghost.matrix.copy(designed);
      ghost.add(triad(axis, 0.6));
      if (geometry) ghost.add(box(geometry, 0x9aa3b0, 0.5));
      nominal.add(ghost);
    }
  }
  if (grid) scene.remove(grid);
  const span = Math.max(2, Math.ceil(size * 1.5));
  grid = new THREE.GridHelper(span, span * 10, 0xc8ced8, 0xe6e9ee);
  grid.rotation.x = Math.PI / 2; // the grid lies in the x-y plane: z is up
  scene.add(grid);
  if (reframe && controls) {
    const centre = bounds.isEmpty() ? new THREE.Vector3() : bounds.getCenter(new THREE.Vector3());
    controls.target.copy(centre);
    camera.position.copy(centre).add(new THREE.Vector3(1.2, -1.6, 1.0).multiplyScalar(size));
    camera.near = size / 1000;
    camera.far = size * 100;
    camera.updateProjectionMatrix();
    controls.update();
  }
  render();
}

// Each feature's latest measurement: its probe points (world frame) coloured by the size
// of their residual, green (0) to red (the largest of all).
async function drawResiduals() {
  clear(probes);
  state.probeCount = 0;
  if (!$("show-residuals").checked) { render(); return; }
  const w = encodeURIComponent(state.world);
  const features = await getJSON(`/worlds/${w}/features`);
  const measured = features.filter((f) => f.latest_measurement && f.latest_measurement.measured);
  const sets = await Promise.all(measured.map((f) =>
    getJSON(`/worlds/${w}/features/${encodeURIComponent(f.name)}/measurements?points=true&limit=1`)));
  const largest = Math.max(1e-12, ...sets.flatMap(([m]) => m.residuals.map(Math.abs)));
  for (const [m] of sets) {
    const positions = [];
    const colours = [];
    m.points.forEach((p, i) => {
      positions.push(...p);
      const t = Math.min(1, Math.abs(m.residuals[i] ?? 0) / largest);
      colours.push(t, 1 - t, 0.1);
    });
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.Float32BufferAttribute(positions, 3));
    geometry.setAttribute("color", new THREE.Float32BufferAttribute(colours, 3));
    const material = new THREE.PointsMaterial({ size: 6, sizeAttenuation: false,
                                                vertexColors: true });
    probes.add(new THREE.Points(geometry, material));
    state.probeCount += m.points.length;
  }
  $("residual-scale").textContent = sets.length
    ? `residuals: green 0 … red ${(largest * 1e6).toFixed(1)} µm` : "";
  render();
}

// ---------------------------------------------------------------- the tree panel
function drawTree(nodes) {
  const children = new Map();
  nodes.forEach((n) => {
    if (!children.has(n.parent)) children.set(n.parent, []);
    children.get(n.parent).push(n);
  });
  const list = (parent) => {
    const ul = document.createElement("ul");
    for (const node of children.get(parent) || []) {
      const li = document.createElement("li");
      const label = document.createElement("span");
      label.className = node.affixment;
      const calibrated = JSON.stringify(node.pose.matrix) !== JSON.stringify(node.nominal_pose.matrix);
      label.innerHTML = `<b class="${calibrated ? "calibrated" : ""}"></b><span class="kind"></span>`;
      label.querySelector("b").textContent = node.name;
      label.querySelector(".kind").textContent = node.kind;
      label.dataset.name = node.name;
      if (node.name === state.selected) label.classList.add("selected");
      label.addEventListener("click", () => select(node.name));
      li.append(label);
      if (children.has(node.name)) li.append(list(node.name));
      ul.append(li);
    }
    return ul;
  };
  const tree = list("world");
  tree.id = "tree";
  tree.className = "tree";
  $("tree").replaceWith(tree);
}

function select(name) {
  state.selected = name;
  const node = state.nodes.find((n) => n.name === name);
  document.querySelectorAll(".tree span.selected").forEach((s) => s.classList.remove("selected"));
  document.querySelector(`.tree span[data-name="${CSS.escape(name)}"]`)?.classList.add("selected");
  if (!node) { $("details").hidden = true; return; }
  $("details").hidden = false;
  $("details-name").textContent = `${node.name} (${node.kind}, ${node.affixment} on ${node.parent})`;
  const p = node.world_pose.position.map((v) => v.toFixed(4)).join(", ");
  const q = node.world_pose.quaternion.map((v) => v.toFixed(6)).join(", ");
  $("details-pose").textContent = `world position [${p}] m\nquaternion [${q}]`;
}

// ---------------------------------------------------------------- data flow
async function loadWorld(reframe) {
  const [world, nodes] = await Promise.all([
    getJSON(`/worlds/${encodeURIComponent(state.world)}`),
    getJSON(`/worlds/${encodeURIComponent(state.world)}/nodes`),
  ]);
  if (reframe || !feed) follow(state.world, world.last_event ?? 0);
  state.revision = world.revision;
  state.nodes = nodes;
  $("node-count").textContent = String(nodes.length);
  $("revision").textContent = String(world.revision);
  drawTree(nodes);
  drawScene(nodes, reframe);
  await drawResiduals();
  if (state.selected) select(state.selected);
  document.body.dataset.revision = String(world.revision);
}

// Live updates from the change feed (server-sent events); polling stays as a fallback.
const ACTIONS = ["created", "changed", "moved", "attached", "detached", "edited", "deleted",
                 "joints", "calibrated", "reverted", "conditioned", "rederived", "located"];
let feed = null;
let pending = null;

function follow(world, lastEvent) {
  if (feed) feed.close();
  // EventSource cannot send headers: the token goes as access_token (GET only).
  const auth = TOKEN ? `&access_token=${encodeURIComponent(TOKEN)}` : "";
  feed = new EventSource(`${API}/worlds/${encodeURIComponent(world)}/events?after=${lastEvent}${auth}`);
  const refresh = () => {
    clearTimeout(pending);
    pending = setTimeout(() => loadWorld(false).catch(() => {}), 50); // one redraw per burst
  };
  for (const action of ACTIONS) feed.addEventListener(action, refresh);
  feed.onerror = () => { $("status").textContent = "live updates paused; polling"; };
}

async function poll() {
  try {
    if (state.world) {
      const world = await getJSON(`/worlds/${encodeURIComponent(state.world)}`);
      if (world.revision !== state.revision) await loadWorld(false);
    }
    $("status").textContent = "";
  } catch (error) {
    $("status").textContent = `cannot refresh: ${error.message}`;
  }
  setTimeout(poll, POLL_MS);
}

async function start() {
  setUpRenderer();
  const { worlds } = await getJSON("/worlds");
  const wanted = new URLSearchParams(location.search).get("world");
  const select = $("world");
  for (const w of worlds) select.add(new Option(`${w.name} (${w.node_count})`, w.name));
  state.world = worlds.some((w) => w.name === wanted) ? wanted : worlds[0]?.name ?? null;
  if (!state.world) {
    $("status").textContent = "No worlds yet: create one, or `rworld apply` a cell file.";
  } else {
    select.value = state.world;
    await loadWorld(true);
  }
  select.addEventListener("change", async () => {
    state.world = select.value;
    state.selected = null;
    history.replaceState(null, "", `?world=${encodeURIComponent(state.world)}`);
    await loadWorld(true);
  });
  for (const id of ["show-nominal", "show-axes"]) {
    $(id).addEventListener("change", () => drawScene(state.nodes, false));
  }
  $("show-residuals").addEventListener("change", () => drawResiduals());
  document.body.dataset.ready = "true";
  setTimeout(poll, POLL_MS);
}

// For tests and the curious: what is drawn, from the browser's console.
window.rworldViewer = {
  state, scene, camera,
  drawn: () => current.children.length,
  live: () => feed !== null && feed.readyState === EventSource.OPEN,
  probes: () => state.probeCount || 0,
};

start().catch((error) => {
  $("status").textContent = `viewer failed to start: ${error.message}`;
});
