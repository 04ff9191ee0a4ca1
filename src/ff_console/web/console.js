// ff console: the live 3D scene of the chaser, the target and the singular regions; the panels; the inputs.
// Everything comes from the console server's WebSocket (/ws): "hello" (URDFs, joint names and limits),
// "regions", "scene" (state and what the kinematics adds), "status" (ff_teleop's), "capture" (ff_sim's
// capture status and contact force), "prediction" (ff_predictor's predicted present over a delayed link: the
// scene is then drawn at it, the telemetry as a ghost), plan progress/result, replies and rejections. Twists go out only while this page has focus and an input is held.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import URDFLoader from 'urdf-loader';

const DEG = Math.PI / 180;
const SEND_PERIOD_MS = 20;            // inputs read and handed to the twist sender at 50 Hz
const PANEL_PERIOD_MS = 100;           // panels (gauges, joints) at 10 Hz; the 3D scene at every update
const STALE_S = 0.5;                  // no status / scene for this long: the banner says so
const PLOT_WINDOW_S = 30;
// A prediction is shown while they keep coming: until none came for this long, or for 3 of their intervals.
const PREDICTION_STALE_S = 2.0;
const MANIPULABILITY_FLOOR = 1e-3;    // ff_teleop's singularity barrier
const DISTANCE_FLOOR = 0.5;           // m, section 5.2's minimum chaser-target distance
const DEAD_ZONE = 0.15;               // gamepad sticks
const MOTION_KEYS = {
  w: [0, 1], s: [0, -1], a: [1, 1], d: [1, -1], r: [2, 1], f: [2, -1],
  i: [3, 1], k: [3, -1], j: [4, 1], l: [4, -1], u: [5, 1], o: [5, -1],
};
// Warnings by status code name: [severity, headline].
const WARNINGS = {
  DECELERATE_FOR_SINGULARITY: ['warn', 'DECELERATING: near a singularity'],
  HALT_FOR_SINGULARITY: ['bad', 'HALTED: singularity'],
  JOINT_RATE_SCALED: ['warn', 'JOINT RATE LIMIT: motion scaled down'],
  JOINT_BOUND: ['warn', 'JOINT BOUND: a joint is at its limit'],
  TOO_CLOSE_TO_TARGET: ['bad', 'TOO CLOSE TO THE TARGET'],
  COMMAND_STALE: ['bad', 'STALE: arm halted'],   // unless idle (IDLE below)
  INVALID_COMMAND: ['bad', 'INVALID COMMAND: arm halted'],
  PAUSED: ['info', 'PAUSED'],
};

// ff_teleop's reasons when the operator sends nothing (ff_teleop.command_age): an idle arm, no warning —
// in jog it holds still (COMMAND_STALE), in track it holds the docking point (NO_WARNING).
const IDLE = /no command (received|for )/;
// Tracking without the operator's correction for another reason: its commands arrive stale and are dropped.
const DROPPED = /no operator correction/;
const SKELETON_AXIS = 0.12;           // m, half length of a joint axis drawn where its link has no <visual>

const $ = (id) => document.getElementById(id);
const stats = { sceneUpdates: 0, frames: 0, latencies: [], errors: [], started: performance.now() };
const ui = { frame: 'world', mode: null, paused: false, lastStatus: null, lastStatusAt: 0, lastSceneAt: 0, statusCount: 0, capture: null };
window.ffConsole = {
  stats, ui, ghostVisible: () => !!ghostChaser?.visible, targetHeld: () => !!target?.userData.held, skeleton: () => skeletonOf(chaser), lastScene: () => lastScene,
  // for tests: the prediction shown (null: none), and where a body of the scene draws a link (world pose)
  prediction: () => (prediction.shown ? prediction.last : null),
  delayedGhostVisible: () => !!(delayedChaser?.visible || delayedTarget?.visible),
  linkPose: (body, link) => {   // a link of a body, or (no link) the body's root
    const object = { chaser, target, delayedChaser, delayedTarget }[body];
    return worldPose(link ? object?.links[link] : object);
  },
  arrivalPose: () => (arrivalAxes.visible ? worldPose(arrivalAxes) : null),
  series: () => series,
};

// ------------------------------------------------------------------------------------------ the scene
const canvas = $('scene');
// No antialiasing and one pixel per CSS pixel: the scene must stay live (>= 20 updates/s) in software GL.
// The 3D view's resolution: ?scale=S fixes it (0.25..2 of the CSS pixels); by default it starts at 1 and
// steps down to 0.5 while the page draws fewer than 20 frames/s (without a GPU the pixels are the cost).
const SCALE_PARAMETER = parseFloat(new URLSearchParams(location.search).get('scale'));
const AUTO_SCALE = !(SCALE_PARAMETER > 0);
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false });
renderer.setPixelRatio(AUTO_SCALE ? 1 : Math.min(2, Math.max(0.25, SCALE_PARAMETER)));
const frameTimes = [];
function adaptScale(now) {
  frameTimes.push(now);
  while (frameTimes.length && frameTimes[0] < now - 2000) frameTimes.shift();
  if (!AUTO_SCALE || frameTimes.length < 5 || now - (adaptScale.last ?? 0) < 2000) return;
  const fps = (frameTimes.length - 1) / ((now - frameTimes[0]) / 1000);
  const scale = renderer.getPixelRatio();
  if (fps < 20 && scale > 0.5) {
    renderer.setPixelRatio(Math.max(0.5, scale * 0.75));
    adaptScale.last = now;
  }
  stats.renderScale = renderer.getPixelRatio();
}
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x05070a);
const camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
camera.up.set(0, 0, 1);                       // ROS: z up (REP 103); the scene keeps ROS axes
camera.position.set(-3.5, -6.5, 4.0);
window.ffConsole.camera = camera;          // for tests and benchmarks: where the scene is seen from
const orbit = new OrbitControls(camera, canvas);
orbit.target.set(1.8, 0.4, 0.2);
orbit.update();
scene.add(new THREE.HemisphereLight(0xdde6ff, 0x202830, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 2.0);
sun.position.set(-4, -6, 8);
scene.add(sun);
const worldAxes = new THREE.AxesHelper(0.5);
scene.add(worldAxes);
const grid = new THREE.GridHelper(20, 40, 0x263040, 0x161c24);
grid.rotation.x = Math.PI / 2;
grid.position.z = -1.5;
scene.add(grid);

const loader = new URDFLoader();
let chaser = null, target = null, ghostChaser = null, ghostTarget = null, regions = null;
let delayedChaser = null, delayedTarget = null;   // the last telemetry, drawn as a ghost while predicting
let jointNames = [], limits = null, rootLink = 'base_link';
const eeAxes = axes(0.25, 1.0), desiredAxes = axes(0.35, 1.0, 0x40e0ff), dockingAxes = axes(0.15, 0.8);
const dockingPoint = sphere(0.03, 0xffd23f);
const desiredMarker = new THREE.Mesh(new THREE.SphereGeometry(0.06, 16, 10),
  new THREE.MeshBasicMaterial({ color: 0x40e0ff, wireframe: true, transparent: true, opacity: 0.8 }));
desiredAxes.add(desiredMarker);
const nearestPoint = sphere(0.04, 0xff4df0);
const wristPoint = sphere(0.025, 0xff4df0);
const nearestLine = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3()]),
  new THREE.LineBasicMaterial({ color: 0xff4df0 }));
const heldLine = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3()]),
  new THREE.LineBasicMaterial({ color: 0x3fb950 }));   // tool to docking point, while the target is held
heldLine.visible = false;
scene.add(heldLine);
const circle = new THREE.LineLoop(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xffd23f }));
// Where the tool will be when a command sent now arrives (the prediction's, uplink delay ahead).
const arrivalAxes = axes(0.15, 1.0, 0xff9f1a);
arrivalAxes.add(sphere(0.025, 0xff9f1a));
for (const object of [eeAxes, desiredAxes, dockingAxes, dockingPoint, circle, arrivalAxes]) { object.visible = false; scene.add(object); }
for (const object of [nearestPoint, wristPoint, nearestLine]) object.visible = false;

function axes(size, opacity, tint) {
  const helper = new THREE.AxesHelper(size);
  if (tint !== undefined) {
    const colour = new THREE.Color(tint);
    helper.setColors(colour, colour.clone().multiplyScalar(0.75), colour.clone().multiplyScalar(0.5));
  }
  helper.material.linewidth = 2;
  helper.material.transparent = opacity < 1;
  helper.material.opacity = opacity;
  return helper;
}

function sphere(radius, colour) {
  return new THREE.Mesh(new THREE.SphereGeometry(radius, 16, 12), new THREE.MeshBasicMaterial({ color: colour }));
}

function setPose(object, pose) {               // pose: [x y z qx qy qz qw] in world
  object.position.set(pose[0], pose[1], pose[2]);
  object.quaternion.set(pose[3], pose[4], pose[5], pose[6]);
}

function worldPose(object) {                   // [x y z qx qy qz qw] in world, as drawn (null: none)
  if (!object) return null;
  object.updateWorldMatrix(true, false);
  const position = new THREE.Vector3(), rotation = new THREE.Quaternion();
  object.matrixWorld.decompose(position, rotation, new THREE.Vector3());
  return [...position.toArray(), rotation.x, rotation.y, rotation.z, rotation.w];
}

function paint(robot, colour, opacity) {
  robot.traverse((node) => {
    if (node.isMesh) {
      node.material = new THREE.MeshPhongMaterial({ color: colour, transparent: opacity < 1, opacity, shininess: 40,
        depthWrite: opacity >= 1 });
    }
  });
}

// A link without a <visual> (a dynamics model's) is drawn as a skeleton: a segment from its origin to each
// child joint (the kinematic tree) and, where a moving joint leads to it, that joint's axis.
function addSkeleton(robot, colour, opacity) {
  const bare = (link) => link?.isURDFLink && !link.children.some((child) => child.isURDFVisual);
  const material = new THREE.LineBasicMaterial({ color: colour, transparent: opacity < 1, opacity });
  const line = (kind, a, b) => {
    const segment = new THREE.Line(new THREE.BufferGeometry().setFromPoints([a, b]), material);
    segment.userData.skeleton = kind;
    return segment;
  };
  for (const joint of Object.values(robot.joints)) {
    if (bare(joint.parent)) joint.parent.add(line('link', new THREE.Vector3(), joint.position.clone()));
    const child = joint.children.find((object) => object.isURDFLink);
    if (joint.jointType !== 'fixed' && bare(child)) {
      const half = joint.axis.clone().multiplyScalar(SKELETON_AXIS);
      joint.add(line('axis', half.clone().negate(), half));
    }
  }
}

// The skeleton drawn: its segments' end points in world coordinates, by kind (for tests and the legend).
function skeletonOf(robot) {
  const drawn = { link: [], axis: [] };
  robot?.updateMatrixWorld(true);
  robot?.traverse((object) => {
    if (!object.userData.skeleton) return;
    const points = object.geometry.attributes.position;
    drawn[object.userData.skeleton].push([0, 1].map((k) =>
      new THREE.Vector3().fromBufferAttribute(points, k).applyMatrix4(object.matrixWorld).toArray()));
  });
  return drawn;
}

function buildRobots(hello) {
  for (const object of [chaser, target, ghostChaser, ghostTarget, delayedChaser, delayedTarget]) if (object) scene.remove(object);
  chaser = loader.parse(hello.robot_urdf);
  paint(chaser, 0xb8c2d0, 1.0);
  addSkeleton(chaser, 0xe8eef6, 1.0);
  target = loader.parse(hello.target_urdf);
  paint(target, 0xd08a3c, 1.0);
  // Translucent copies, hidden until used: chaser and target of the planned start (green) and of the
  // last telemetry behind a predicted present (blue).
  const translucentPair = (color, chaserOpacity, targetOpacity) => {
    const pair = [loader.parse(hello.robot_urdf), loader.parse(hello.target_urdf)];
    paint(pair[0], color, chaserOpacity);
    addSkeleton(pair[0], color, 0.6);
    paint(pair[1], color, targetOpacity);
    pair[0].visible = pair[1].visible = false;
    return pair;
  };
  [ghostChaser, ghostTarget] = translucentPair(0x7fdc7f, 0.28, 0.2);
  [delayedChaser, delayedTarget] = translucentPair(0xa0b8ff, 0.3, 0.22);
  target.visible = false;
  scene.add(chaser, target, ghostChaser, ghostTarget, delayedChaser, delayedTarget);
  if (regions) chaser.add(regions);
  $('legend-skeleton').classList.toggle('hidden', skeletonOf(chaser).link.length === 0);
}

// The regions fill much of the workspace (our arm's reach limit is one of them): drawn faint, and bright
// where they are near the traced point (the wrist), which is what the operator must see coming.
const regionUniforms = { wrist: { value: new THREE.Vector3(1e6, 0, 0) }, reach: { value: 0.6 }, floor: { value: 0.05 } };
const REGION_MODES = { near: 0.05, all: 0.3, off: null };
let regionMode = 'near';
function regionMaterial(colour) {
  return new THREE.ShaderMaterial({
    uniforms: { ...regionUniforms, colour: { value: colour } },
    vertexShader: `uniform vec3 wrist; uniform float reach; varying float fade;
      void main() {
        fade = 1.0 - clamp(distance(position, wrist) / reach, 0.0, 1.0);
        gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
      }`,
    fragmentShader: `uniform vec3 colour; uniform float floor; varying float fade;
      void main() { gl_FragColor = vec4(colour, max(floor, 0.9 * fade)); }`,
    transparent: true,
    depthWrite: false,
  });
}
$('view-regions').onclick = () => {
  const modes = Object.keys(REGION_MODES);
  regionMode = modes[(modes.indexOf(regionMode) + 1) % modes.length];
  $('view-regions').textContent = `Regions: ${regionMode}`;
  if (regions) regions.visible = REGION_MODES[regionMode] !== null;
  if (REGION_MODES[regionMode] !== null) regionUniforms.floor.value = REGION_MODES[regionMode];
};

// Ramer-Douglas-Peucker: the vertices of a flat [x y z ...] polyline that keep every dropped one within
// `tolerance` (m). The server's curves are sampled finely (its distance uses them whole); software WebGL
// pays per vertex, and 5 mm is below a pixel at the scene's scale: about a fifth of the points remain.
const REGION_TOLERANCE = 0.005;
function simplify(flat, tolerance) {
  const n = flat.length / 3;
  if (n <= 2) return flat;
  const keep = new Uint8Array(n);
  keep[0] = keep[n - 1] = 1;
  const stack = [[0, n - 1]];
  while (stack.length) {
    const [first, last] = stack.pop();
    if (last - first < 2) continue;
    const ax = flat[3 * first], ay = flat[3 * first + 1], az = flat[3 * first + 2];
    const cx = flat[3 * last] - ax, cy = flat[3 * last + 1] - ay, cz = flat[3 * last + 2] - az;
    const length = Math.hypot(cx, cy, cz) || 1;
    let worst = -1, index = -1;
    for (let i = first + 1; i < last; i++) {
      const px = flat[3 * i] - ax, py = flat[3 * i + 1] - ay, pz = flat[3 * i + 2] - az;
      const d = Math.hypot(py * cz - pz * cy, pz * cx - px * cz, px * cy - py * cx) / length;
      if (d > worst) { worst = d; index = i; }
    }
    if (worst > tolerance) { keep[index] = 1; stack.push([first, index], [index, last]); }
  }
  const out = [];
  for (let i = 0; i < n; i++) if (keep[i]) out.push(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]);
  return out;
}

function buildRegions(message) {
  // One LineSegments per colour (a draw call each, not one per curve: there are about a thousand).
  if (regions) regions.parent?.remove(regions);
  const byColour = new Map();
  message.curves.forEach((flat, index) => {
    const key = (message.colours[index] ?? [0.85, 0.1, 0.1]).join(',');
    if (!byColour.has(key)) byColour.set(key, { segments: [], points: [] });
    const entry = byColour.get(key);
    if (flat.length === 3) { entry.points.push(...flat); return; }
    const line = simplify(flat, REGION_TOLERANCE);
    for (let k = 0; k + 5 < line.length; k += 3) entry.segments.push(...line.slice(k, k + 6));
  });
  const group = new THREE.Group();
  for (const [key, { segments, points }] of byColour) {
    const colour = new THREE.Color(...key.split(',').map(Number));
    const lines = new THREE.BufferGeometry();
    lines.setAttribute('position', new THREE.BufferAttribute(new Float32Array(segments), 3));
    group.add(new THREE.LineSegments(lines, regionMaterial(colour)));
    if (points.length) {
      const dots = new THREE.BufferGeometry();
      dots.setAttribute('position', new THREE.BufferAttribute(new Float32Array(points), 3));
      group.add(new THREE.Points(dots, new THREE.PointsMaterial({ color: colour, size: 0.03 })));
    }
  }
  group.add(nearestPoint, wristPoint, nearestLine);     // region points are in the root link (base_link)
  regions = group;
  if (chaser) chaser.add(regions);
}

let pendingScene = null, pendingPrediction = null, lastScene = null, lastPanelUpdate = 0;
// The telemetry: the panels always; the 3D scene, or while a prediction is shown the ghost of the delayed truth.
function applyScene(message) {
  if (!chaser) return;
  if (prediction.shown) drawDelayed(message); else drawState(message);
  const now = performance.now();
  if (now - lastPanelUpdate > PANEL_PERIOD_MS) {     // the DOM is repainted in software too: 10 Hz is plenty
    lastPanelUpdate = now;
    updateJoints(message.q, message.qdot, message.stamp);
    showGauges(message);
  }
  record('max_rate', message.qdot ? Math.max(...message.qdot.map((v, i) => Math.abs(v) / rateLimit(i))) : null);
  lastScene = message;
}

// The scene's live items at a state: the telemetry's ("scene"), or the predicted present ("prediction").
let drawn = null;
function drawState(message) {
  drawn = message;
  setPose(chaser, message.base);
  message.q.forEach((value, index) => chaser.setJointValue(jointNames[index], value));
  setPose(eeAxes, message.ee);
  eeAxes.visible = true;
  const hasTarget = message.target !== null;
  target.visible = hasTarget;
  for (const object of [desiredAxes, dockingAxes, dockingPoint, circle]) object.visible = hasTarget;
  if (hasTarget) {
    setPose(target, message.target);
    setPose(dockingAxes, message.docking);
    setPose(dockingPoint, message.docking);
    setPose(desiredAxes, message.desired_ee);
    desiredAxes.visible = ui.mode === 'track' || ui.mode === null;
    drawCircle(message.docking_circle);
    if (heldLine.visible) heldLine.geometry.setFromPoints([eeAxes.position, dockingPoint.position]);
  }
  const near = message.nearest_region_point !== null;
  nearestPoint.visible = wristPoint.visible = nearestLine.visible = near;
  if (near) {
    nearestPoint.position.fromArray(message.nearest_region_point);
    wristPoint.position.fromArray(message.wrist);
    regionUniforms.wrist.value.fromArray(message.wrist);
    nearestLine.geometry.setFromPoints([wristPoint.position, nearestPoint.position]);
  }
}

function drawDelayed(message) {
  setPose(delayedChaser, message.base);
  message.q.forEach((value, index) => delayedChaser.setJointValue(jointNames[index], value));
  delayedChaser.visible = true;
  delayedTarget.visible = message.target !== null;
  if (message.target !== null) setPose(delayedTarget, message.target);
}

// ff_predictor's predicted present (issue 20), while it keeps coming: the scene drawn at it, the last
// telemetry as a ghost, the tool on the arrival of a command sent now, the delays and the prediction's error.
const prediction = { shown: false, last: null, at: 0, timeout: PREDICTION_STALE_S };
function applyPrediction(message) {
  if (!chaser) return;
  const now = performance.now();
  if (prediction.last) prediction.timeout = Math.max(PREDICTION_STALE_S, (3 * (now - prediction.at)) / 1000);
  Object.assign(prediction, { last: message, at: now });
  showPrediction(true);
  drawState(message);
  if (lastScene) drawDelayed(lastScene);
  setPose(arrivalAxes, message.ee_at_arrival);
  const [down, up] = [message.downlink_delay, message.uplink_delay];
  $('link-delays').textContent = `downlink ${down.toFixed(3)} s · uplink ${up.toFixed(3)} s · round trip ${(down + up).toFixed(3)} s`;
  $('prediction-error').textContent = message.position_error === null ? 'not checked yet'
    : `${(1000 * message.position_error).toFixed(1)} mm, ${(message.orientation_error / DEG).toFixed(2)}°`;
  $('predicted-status').textContent = `${message.status} (${message.mode})`;
  record('prediction_error', message.position_error);
  record('downlink', down);
}

function showPrediction(shown) {
  if (prediction.shown === shown) return;
  prediction.shown = shown;
  arrivalAxes.visible = shown;
  for (const id of ['prediction-panel', 'legend-delayed', 'legend-arrival']) $(id).classList.toggle('hidden', !shown);
  if (shown) return;
  delayedChaser.visible = delayedTarget.visible = false;
  prediction.last = null;
  for (const name of ['prediction_error', 'downlink']) series[name].length = 0;
  if (lastScene) drawState(lastScene);
}

function checkPrediction() {
  if (prediction.shown && performance.now() - prediction.at > prediction.timeout * 1000) showPrediction(false);
}

function drawCircle(c) {
  const axis = new THREE.Vector3(...c.axis);
  const u = new THREE.Vector3(1, 0, 0);
  if (Math.abs(u.dot(axis)) > 0.9) u.set(0, 1, 0);
  u.sub(axis.clone().multiplyScalar(u.dot(axis))).normalize();
  const v = new THREE.Vector3().crossVectors(axis, u);
  const centre = new THREE.Vector3(...c.centre);
  const points = [];
  for (let k = 0; k < 96; k++) {
    const angle = (2 * Math.PI * k) / 96;
    points.push(centre.clone().addScaledVector(u, c.radius * Math.cos(angle)).addScaledVector(v, c.radius * Math.sin(angle)));
  }
  circle.geometry.setFromPoints(points);
}

// Views: the orbit camera, or the chaser's: from behind the arm mount, toward the target.
let view = 'orbit';
function chaserView() {
  if (!chaser || !drawn) return;
  const base = new THREE.Vector3(...drawn.base.slice(0, 3));
  const look = drawn.target ? new THREE.Vector3(...drawn.target.slice(0, 3)) : base.clone().add(new THREE.Vector3(3, 0, 0));
  const rotation = new THREE.Quaternion(...drawn.base.slice(3));
  const eye = base.clone().add(new THREE.Vector3(-0.2, -0.9, 1.1).applyQuaternion(rotation));
  camera.position.copy(eye);
  camera.lookAt(look);
}
$('view-orbit').onclick = () => { view = 'orbit'; orbit.enabled = true; selectView(); };
$('view-chaser').onclick = () => { view = 'chaser'; orbit.enabled = false; selectView(); };
function selectView() {
  $('view-orbit').classList.toggle('selected', view === 'orbit');
  $('view-chaser').classList.toggle('selected', view === 'chaser');
}

function resize() {
  const { clientWidth: w, clientHeight: h } = canvas;
  if (canvas.width !== Math.floor(w * renderer.getPixelRatio()) || canvas.height !== Math.floor(h * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
  }
}

function frame(now) {
  adaptScale(now);
  resize();
  const message = pendingScene;
  pendingScene = null;
  if (message) applyScene(message);
  const predicted = pendingPrediction;
  pendingPrediction = null;
  if (predicted) applyPrediction(predicted);
  checkPrediction();
  if (view === 'chaser') chaserView(); else orbit.update();
  renderer.render(scene, camera);
  stats.frames += 1;
  if (message) {
    stats.sceneUpdates += 1;
    stats.latencies.push(Date.now() / 1000 - message.stamp);   // stamp of the joint state -> drawn
    if (stats.latencies.length > 5000) stats.latencies.shift();
    stats.lastDrawnStamp = message.stamp;
  }
  placeRegionLabel();
  drawPlots();
  checkStale();
  requestAnimationFrame(frame);
}

function placeRegionLabel() {
  const label = $('region-label');
  if (!drawn || drawn.nearest_region_point === null || !nearestPoint.visible) { label.classList.add('hidden'); return; }
  const p = nearestPoint.getWorldPosition(new THREE.Vector3()).project(camera);
  label.classList.remove('hidden');
  label.style.left = `${((p.x + 1) / 2) * canvas.clientWidth}px`;
  label.style.top = `${((1 - p.y) / 2) * canvas.clientHeight}px`;
  label.textContent = `singular region ${(drawn.region_distance * 100).toFixed(1)} cm`;
}

// ------------------------------------------------------------------------------------------- panels
function buildJointRows() {
  $('joint-rows').innerHTML = '';
  jointNames.forEach((name, i) => {
    const row = document.createElement('tr');
    row.id = `joint-${name}`;
    row.innerHTML = `<td class="name">${name.replace(/[^\w-]/g, '')}</td>
      <td><div class="bar position"><div class="margin lo"></div><div class="margin hi"></div><div class="pos"></div></div></td>
      <td><div class="bar rate"><div class="fill"></div></div></td><td class="value rate-value"></td>`;
    $('joint-rows').append(row);
  });
}

// The joint rate limit the bars are against: ff_teleop's enforced one (~/joint_rate_limits), the URDF's
// until that is known; a joint with neither shows no bar.
function rateLimit(i) {
  return limits.rate_limits?.[i] ?? limits.velocity_limits[i] ?? Infinity;
}

function showRateHeader() {
  const enforced = !!limits.rate_limits;
  $('rate-header').textContent = enforced ? 'rate / limit' : 'rate / URDF limit';
  $('rate-header').title = enforced ? 'joint rate against the limit ff_teleop enforces'
    : "ff_teleop's enforced limits not received yet: against the URDF's velocity limits";
}

function updateJoints(q, qdot, stamp) {
  ui.jointsStamp = stamp;   // the joint state the panel shows
  jointNames.forEach((name, i) => {
    const row = $(`joint-${name}`);
    const lower = limits.lower[i], upper = limits.upper[i];
    const bounded = lower !== null && upper !== null;
    const fraction = bounded ? (q[i] - lower) / (upper - lower) : 0.5 + (Math.atan2(Math.sin(q[i]), Math.cos(q[i])) / (2 * Math.PI));
    row.querySelector('.pos').style.left = `calc(${(100 * Math.min(1, Math.max(0, fraction))).toFixed(2)}% - 2px)`;
    const margin = bounded ? (5 * DEG) / (upper - lower) : 0;
    row.querySelector('.lo').style.cssText = `left:0;width:${100 * margin}%`;
    row.querySelector('.hi').style.cssText = `right:0;width:${100 * margin}%`;
    row.classList.toggle('bound', bounded && (q[i] - lower < 5 * DEG || upper - q[i] < 5 * DEG));
    row.title = `${name}: ${(q[i] / DEG).toFixed(1)}°` + (bounded ? ` in [${(lower / DEG).toFixed(0)}°, ${(upper / DEG).toFixed(0)}°]` : ' (continuous)');
    const rate = qdot ? Math.abs(qdot[i]) / rateLimit(i) : 0;
    const bar = row.querySelector('.rate');
    bar.querySelector('.fill').style.width = `${Math.min(100, 100 * rate).toFixed(1)}%`;
    bar.classList.toggle('high', rate > 0.8);
    bar.classList.toggle('limit', rate > 0.99);
    row.querySelector('.rate-value').textContent = qdot ? `${(qdot[i] / DEG).toFixed(2)}°/s` : '';
    bar.title = Number.isFinite(rateLimit(i)) ? `limit ${(rateLimit(i) / DEG).toFixed(2)}°/s` : 'no limit';
  });
}

function gauge(id, value, text, fraction, markFraction, severity) {
  const element = $(id);
  element.querySelector('.fill').style.width = `${(100 * Math.min(1, Math.max(0, fraction))).toFixed(1)}%`;
  const mark = element.querySelector('.mark');
  if (mark) mark.style.left = `${(100 * markFraction).toFixed(1)}%`;
  element.querySelector('.value').textContent = text;
  element.classList.toggle('warn', severity === 'warn');
  element.classList.toggle('bad', severity === 'bad');
}

function showGauges(message) {
  // J*'s manipulability (ff_kinematics) and the chaser-target distance the barrier acts on, at this state
  const m = message.manipulability;
  const logFraction = (v) => (Math.log10(Math.max(v, 1e-5)) + 5) / 5;   // 1e-5 .. 1: the floor sits at 40 %
  gauge('g-manipulability', m, m === null ? 'not known' : m.toExponential(2), m === null ? 0 : logFraction(m),
    logFraction(MANIPULABILITY_FLOOR), m !== null && m < MANIPULABILITY_FLOOR ? 'bad' : m !== null && m < 3 * MANIPULABILITY_FLOOR ? 'warn' : 'ok');
  const d = message.target_distance;
  gauge('g-distance', d, d === null ? 'no target' : `${d.toFixed(3)} m`, d === null ? 0 : d / 3, DISTANCE_FLOOR / 3,
    d !== null && d < DISTANCE_FLOOR ? 'bad' : d !== null && d < 1.5 * DISTANCE_FLOOR ? 'warn' : 'ok');
  // the traced point's distance to the nearest region (what ff_teleop's status carries while it resolves)
  const r = message.region_distance;
  gauge('g-region', r, r === null ? 'not known' : `${(100 * r).toFixed(1)} cm`, r === null ? 0 : r / 0.5, 0,
    r !== null && r < 0.05 ? 'warn' : 'ok');
  record('manipulability', m);
  record('distance', d);
  record('region', r);
}

function applyStatus(status) {
  ui.lastStatus = status;
  ui.lastStatusAt = performance.now();
  ui.statusCount += 1;
  ui.mode = status.mode;
  $('mode').textContent = status.mode.toUpperCase();
  $('btn-mode').textContent = status.mode === 'track' ? 'Jog' : 'Track';
  $('status-code').textContent = status.code_name;
  $('status-text').textContent = status.text;
  ui.paused = status.code_name === 'PAUSED';
  $('paused').classList.toggle('hidden', !ui.paused);
  $('btn-pause').textContent = ui.paused ? 'Resume' : 'Pause';
  $('tracking-error').textContent = status.mode === 'track'
    ? `${(1000 * status.position_error).toFixed(1)} mm, ${(status.orientation_error / DEG).toFixed(2)}°` : 'jogging';
  $('scale').textContent = status.scale === null ? '–' : status.scale.toFixed(2);
  record('tracking', status.mode === 'track' ? status.position_error : null);
  showBanner();
}

// ff_sim's capture status: each error against its tolerance (a bar spanning twice the tolerance, the mark
// at the tolerance; green inside, red outside), the plant's own verdict (in_tolerance) on the indicator,
// the contact force while there is contact; once captured the target is drawn held (tinted, its docking
// point joined to the tool), where the plant's target_pose puts it.
const CAPTURE_GAUGES = [
  ['c-position', 1000, 'mm'], ['c-angle', 1 / DEG, '°'], ['c-speed', 1000, 'mm/s'], ['c-rate', 1 / DEG, '°/s'],
];
function applyCapture(message) {
  ui.capture = message;
  $('capture-state').textContent = message.state;
  $('capture-reason').textContent = message.reason;
  const indicator = $('capture-indicator');
  indicator.className = `chip ${message.in_tolerance ? 'inside' : 'outside'}`;
  const over = [];
  CAPTURE_GAUGES.forEach(([id, scale, unit], i) => {
    const error = message.errors[i], bound = message.tolerances[i];
    if (error === null || bound === null) {
      gauge(id, error, error === null ? 'not known' : `${(scale * error).toFixed(1)} ${unit}`, 0, 0.5, 'ok');
      return;
    }
    const margin = scale * (error - bound);
    const text = margin > 0 ? `${(scale * error).toFixed(1)} ${unit}, ${margin.toFixed(1)} over`
      : `${(scale * error).toFixed(1)} ${unit}, ${(-margin).toFixed(1)} inside`;
    gauge(id, error, text, error / (2 * bound), 0.5, margin > 0 ? 'bad' : 'ok');
    $(id).title = `tolerance ${(scale * bound).toFixed(1)} ${unit}`;
    if (margin > 0) over.push(`${$(id).querySelector('.label').textContent} +${margin.toFixed(1)} ${unit}`);
  });
  indicator.textContent = message.in_tolerance ? 'IN TOLERANCE' : `outside tolerance${over.length ? `: ${over.join(', ')}` : ''}`;
  const force = message.contact_force;
  $('contact-force').textContent = force > 0
    ? `${force.toFixed(1)} N` + (message.max_contact_force ? ` (limit ${message.max_contact_force.toFixed(0)} N)` : '')
    : 'no contact';
  holdTarget(message.state === 'captured');
  showBanner();
}

function holdTarget(held) {
  if (!target || target.userData.held === held) return;
  target.userData.held = held;
  target.traverse((node) => { if (node.isMesh) node.material.emissive.setHex(held ? 0x1f6f2a : 0x000000); });
  heldLine.visible = held;
  $('legend-held').classList.toggle('hidden', !held);
}

function showBanner() {
  const banner = $('banner');
  let severity = null, headline = '', detail = '';
  const now = performance.now();
  if (!socket || socket.readyState !== WebSocket.OPEN) {
    [severity, headline, detail] = ['bad', 'NO CONNECTION TO THE CONSOLE SERVER', 'reconnecting… no command is sent'];
  } else if (!ui.lastStatus || now - ui.lastStatusAt > STALE_S * 1000) {
    [severity, headline, detail] = ['bad', 'STALE: no status from ff_teleop', `nothing on ${'/ff_teleop/status'} for more than ${STALE_S} s`];
  } else if (now - ui.lastSceneAt > STALE_S * 1000) {
    [severity, headline, detail] = ['bad', 'STALE: no joint states', 'the scene is not live'];
  } else if (ui.capture && ['missed', 'released'].includes(ui.capture.state)) {
    [severity, headline, detail] = ['bad', `${ui.capture.state.toUpperCase()}: the target is not held`, ui.capture.reason];
  } else if (ui.lastStatus.code_name === 'COMMAND_STALE' && IDLE.test(ui.lastStatus.text)) {
    severity = null;                      // idle: no operator command, the arm holds still (normal)
  } else if (ui.lastStatus.code_name === 'NO_WARNING' && DROPPED.test(ui.lastStatus.text) && !IDLE.test(ui.lastStatus.text)) {
    [severity, headline, detail] = ['warn', 'COMMANDS DROPPED: they arrive stale; the arm holds the docking point', ui.lastStatus.text];
  } else if (WARNINGS[ui.lastStatus.code_name]) {
    [severity, headline] = WARNINGS[ui.lastStatus.code_name];
    detail = ui.lastStatus.text;
  }
  if (severity === null && ui.capture?.state === 'captured') {
    [severity, headline, detail] = ['ok', 'CAPTURED: the target is held by the tool', ui.capture.reason];
  }
  banner.classList.toggle('hidden', severity === null);
  banner.className = `banner ${severity ?? 'hidden'}`;
  if (severity !== null) banner.innerHTML = `${escapeHtml(headline)}<span class="detail">${escapeHtml(detail)}</span>`;
}

function escapeHtml(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
}

let lastStaleCheck = 0;
function checkStale() {
  const now = performance.now();
  if (now - lastStaleCheck > 200) { lastStaleCheck = now; showBanner(); }
}

// Plots of the last 30 s: one strip per quantity, its floor drawn where it has one.
const series = { manipulability: [], distance: [], region: [], tracking: [], max_rate: [], prediction_error: [], downlink: [] };
const PLOTS = [
  ['manipulability', 'manipulability (log)', (v) => Math.log10(Math.max(v, 1e-6)), -5, 0, Math.log10(MANIPULABILITY_FLOOR), '#3fb950'],
  ['distance', 'chaser–target (m)', (v) => v, 0, 3, DISTANCE_FLOOR, '#4aa3ff'],
  ['region', 'singular region (m)', (v) => v, 0, 0.5, null, '#ff4df0'],
  ['max_rate', 'largest joint rate / limit', (v) => v, 0, 1.1, 1.0, '#f0a020'],
  ['tracking', 'tracking error (m)', (v) => v, 0, 0.1, null, '#40e0ff'],
];
const PREDICTION_PLOTS = [   // in the prediction's panel, while it is shown
  ['prediction_error', 'prediction error (mm)', (v) => 1000 * v, 0, 50, null, '#ff9f1a'],
  ['downlink', 'downlink delay (s)', (v) => v, 0, 5, null, '#a0b8ff'],
];
function record(name, value) {
  const now = performance.now() / 1000;
  const list = series[name];
  list.push([now, value]);
  while (list.length && list[0][0] < now - PLOT_WINDOW_S) list.shift();
}
let lastPlot = 0;
function drawPlots() {
  const now = performance.now();
  if (now - lastPlot < 250) return;
  lastPlot = now;
  drawStrips($('plots'), PLOTS, now);
  if (prediction.shown) drawStrips($('prediction-plots'), PREDICTION_PLOTS, now);
}
function drawStrips(plot, strips, now) {
  const g = plot.getContext('2d');
  const height = plot.height / strips.length, width = plot.width, t1 = now / 1000, t0 = t1 - PLOT_WINDOW_S;
  g.clearRect(0, 0, width, plot.height);
  g.font = '11px system-ui, sans-serif';
  strips.forEach(([name, title, transform, lo, hi, floor, colour], index) => {
    const top = index * height;
    const y = (v) => top + height - 4 - ((transform(v) - lo) / (hi - lo)) * (height - 16);
    g.fillStyle = '#0c1016'; g.fillRect(0, top + 12, width, height - 14);
    g.fillStyle = '#8d99a8'; g.fillText(title, 4, top + 10);
    if (floor !== null) {
      const fy = top + height - 4 - ((floor - lo) / (hi - lo)) * (height - 16);
      g.strokeStyle = '#f04848'; g.setLineDash([4, 3]); g.beginPath(); g.moveTo(0, fy); g.lineTo(width, fy); g.stroke(); g.setLineDash([]);
    }
    g.strokeStyle = colour; g.beginPath();
    let drawing = false;
    for (const [t, v] of series[name]) {
      if (v === null) { drawing = false; continue; }
      const x = ((t - t0) / PLOT_WINDOW_S) * width, py = Math.min(top + height - 2, Math.max(top + 12, y(v)));
      if (drawing) g.lineTo(x, py); else g.moveTo(x, py);
      drawing = true;
    }
    g.stroke();
  });
}

// ------------------------------------------------------------------------------------------ inputs
const held = new Set();
let sending = false;
function speeds() {
  return [parseFloat($('linear-speed').value), parseFloat($('angular-speed').value)];
}
for (const [id, unit] of [['linear-speed', 'm/s'], ['angular-speed', 'rad/s']]) {
  const show = () => { $(`${id}-value`).textContent = `${parseFloat($(id).value).toFixed(3)} ${unit}`; };
  $(id).addEventListener('input', show);
  show();
}

function gamepadTwist() {
  const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter((p) => p && p.connected) : [];
  if (!pads.length) return null;
  const pad = pads[0];
  const stick = (v) => (Math.abs(v) < DEAD_ZONE ? 0 : Math.sign(v) * (Math.abs(v) - DEAD_ZONE) / (1 - DEAD_ZONE));
  const axis = (i) => stick(pad.axes[i] ?? 0);
  const button = (i) => (pad.buttons[i]?.pressed ? 1 : 0);
  // left stick: x forward/back, y left/right; LB/RB: z; right stick: yaw (about z) and pitch (about y)
  const twist = [-axis(1), -axis(0), button(5) - button(4), 0, -axis(3), -axis(2)];
  return twist.some((v) => v !== 0) ? twist : null;
}

function inputTwist() {
  const [linear, angular] = speeds();
  let twist = [0, 0, 0, 0, 0, 0];
  for (const key of held) {
    const [axis, sign] = MOTION_KEYS[key];
    twist[axis] += sign;
  }
  const pad = gamepadTwist();
  const keys = held.size > 0;
  if (!keys && !pad) return null;
  if (!keys) twist = pad;
  const scaled = twist.map((v, i) => v * (i < 3 ? linear : angular));
  // a diagonal of two keys keeps the speed of one (the server's limit is on the norm)
  for (const [from, limit] of [[0, linear], [3, angular]]) {
    const norm = Math.hypot(...scaled.slice(from, from + 3));
    if (norm > limit) for (let i = from; i < from + 3; i++) scaled[i] *= limit / norm;
  }
  return scaled;
}

function canCommand() {
  return document.visibilityState === 'visible' && document.hasFocus() && socket && socket.readyState === WebSocket.OPEN;
}

// The twists themselves go out from a worker (twist_sender.js), 50 Hz, while this page keeps telling it
// the current input: a stall of this page's thread does not break the stream, a frozen or hidden page stops it.
const sender = new Worker('twist_sender.js');
sender.onmessage = (event) => { if (event.data.type === 'rejected') say(`rejected: ${event.data.reason}`); };
function tellSender() {
  const twist = canCommand() ? inputTwist() : null;
  sender.postMessage({ type: 'input', twist, frame: ui.frame });
  sending = twist !== null;
  $('input-state').classList.toggle('active', sending);
}
setInterval(tellSender, SEND_PERIOD_MS);

function stopSending() {
  sender.postMessage({ type: 'input', twist: null, frame: ui.frame });
  sending = false;
}

function releaseAll() {
  held.clear();
  stopSending();
}
window.addEventListener('blur', releaseAll);
document.addEventListener('visibilitychange', () => { if (document.visibilityState !== 'visible') releaseAll(); });
window.addEventListener('pagehide', releaseAll);

window.addEventListener('keydown', (event) => {
  if (event.target instanceof HTMLInputElement || event.ctrlKey || event.metaKey || event.altKey) return;
  const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
  if (MOTION_KEYS[key]) {
    event.preventDefault();
    if (!held.has(key)) { held.add(key); tellSender(); }
    return;
  }
  if (event.repeat) return;
  if (key === ' ') { event.preventDefault(); releaseAll(); }
  else if (key === 't') toggleMode();
  else if (key === 'p') togglePause();
  else if (key === 'e') toggleFrame();
  else if (key === 'g') grasp();
});
window.addEventListener('keyup', (event) => {
  const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
  if (held.delete(key)) tellSender();                                 // at once, not at the next tick
  ui.lastKeyUp = (performance.timeOrigin + event.timeStamp) / 1000;   // s since the epoch, as ROS stamps
});

function toggleMode() { send({ type: 'mode', mode: ui.mode === 'track' ? 'jog' : 'track' }); }
function togglePause() { send({ type: 'pause', paused: !ui.paused }); }
function toggleFrame() {
  ui.frame = ui.frame === 'world' ? 'ee' : 'world';
  $('frame').textContent = ui.frame;
  $('btn-frame').textContent = `Frame: ${ui.frame}`;
}
$('btn-mode').onclick = toggleMode;
$('btn-pause').onclick = togglePause;
$('btn-frame').onclick = toggleFrame;
$('btn-stop').onclick = releaseAll;
$('btn-plan').onclick = () => send({ type: 'plan' });
$('btn-cancel-plan').onclick = () => send({ type: 'cancel_plan' });
$('btn-reset').onclick = () => send({ type: 'reset' });
function grasp() { send({ type: 'grasp' }); }
$('btn-grasp').onclick = grasp;

function showPlanProgress(message) {
  const bar = $('plan-progress');
  bar.max = Math.max(1, message.total);
  bar.value = message.finished;
  $('btn-plan').disabled = message.running;
  $('btn-cancel-plan').disabled = !message.running;
  $('plan-progress-text').textContent = message.running
    ? `${message.finished}/${message.total || '…'} starts` + (message.best_arc_deg !== null ? `, best ${message.best_arc_deg.toFixed(1)}°` : '')
    : '';
  bar.dataset.running = message.running;
}

function showPlanResult(message) {
  window.ffConsole.lastPlan = message;
  const result = $('plan-result');
  result.dataset.jointPositions = JSON.stringify(message.joint_positions);
  result.dataset.success = message.success;
  if (!message.success) { result.textContent = `plan failed: ${message.message}`; return; }
  result.textContent = `planned start: ${message.arc_deg.toFixed(1)}° tracked (${message.stop_reason}), `
    + `q = [${message.joint_positions.map((v) => (v / DEG).toFixed(1)).join(', ')}]°`;
  $('btn-reset').disabled = false;
  if (ghostChaser) {
    setPose(ghostChaser, message.base_pose);
    message.joint_names.forEach((name, i) => ghostChaser.setJointValue(name, message.joint_positions[i]));
    setPose(ghostTarget, message.target_pose);
    ghostChaser.visible = ghostTarget.visible = true;
  }
}

// ---------------------------------------------------------------------------------------- connection
let socket = null;
function send(message) {
  if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
}
function say(text) { $('message').textContent = text; }

function connect() {
  const token = new URLSearchParams(location.search).get('token');
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws${token ? `?token=${encodeURIComponent(token)}` : ''}`;
  socket = new WebSocket(url);
  if (!connect.senderOpened) {
    sender.postMessage({ type: 'open', url: `${url}${token ? '&' : '?'}stream=0` });
    connect.senderOpened = true;
  }
  socket.onopen = () => { $('connection').classList.add('hidden'); };
  socket.onclose = () => {
    sending = false;
    $('connection').textContent = 'connection to the console server lost: reconnecting';
    $('connection').classList.remove('hidden');
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    const message = JSON.parse(event.data);
    switch (message.type) {
      case 'hello':
        rootLink = message.root_link;
        jointNames = message.joint_names;
        // sent again when ff_teleop's rate limits arrive: the robots are rebuilt only for new URDFs
        if (!limits || limits.robot_urdf !== message.robot_urdf || limits.target_urdf !== message.target_urdf) {
          buildRobots(message);
        }
        limits = message;
        $('linear-speed').max = message.max_linear_speed;
        $('angular-speed').max = message.max_angular_speed;
        buildJointRows();
        showRateHeader();
        break;
      case 'regions': buildRegions(message); break;
      case 'scene': pendingScene = message; ui.lastSceneAt = performance.now(); break;
      case 'prediction': pendingPrediction = message; break;
      case 'status': applyStatus(message); break;
      case 'capture': applyCapture(message); break;
      case 'plan_progress': showPlanProgress(message); break;
      case 'plan_result': showPlanResult(message); break;
      case 'reply': say(`${message.request}: ${message.message}`); break;
      case 'rejected': say(`rejected: ${message.reason}`); break;
      default: break;
    }
  };
}

connect();
requestAnimationFrame(frame);
