// Playback of recorded rollouts: the model's primitive geoms (from /api/model) posed per frame
// from /api/rollouts/{hash}/poses. One shared WebGL renderer draws every view and copies the
// picture into each view's own 2D canvas, so any number of candidates plays at once without
// running into the browser's limit on WebGL contexts. Without WebGL, a plain 2D projection.
import * as THREE from "three";

const UP = new THREE.Vector3(0, 0, 1);
const CAM_OFFSET = new THREE.Vector3(0.3, -0.8, 0.3); // like the MJCF's tracking camera

let modelPromise = null;
export function loadModel() {
  if (!modelPromise) modelPromise = fetch("/api/model").then(r => {
    if (!r.ok) throw new Error(`model: HTTP ${r.status}`);
    return r.json();
  });
  return modelPromise;
}

const posesCache = new Map();
export function loadPoses(url) {
  if (!posesCache.has(url)) {
    posesCache.set(url, fetch(url).then(r => {
      if (!r.ok) throw new Error(`poses: HTTP ${r.status}`);
      return r.json();
    }).catch(e => { posesCache.delete(url); throw e; }));
  }
  return posesCache.get(url);
}

function makeGeometry(g) {
  const [a, b, c] = g.size;
  switch (g.type) {
    case "box": return new THREE.BoxGeometry(2 * a, 2 * b, 2 * c);
    case "sphere": return new THREE.SphereGeometry(a, 20, 14);
    case "ellipsoid": return new THREE.SphereGeometry(1, 20, 14).scale(a, b, c);
    case "capsule": return new THREE.CapsuleGeometry(a, 2 * b, 6, 14).rotateX(Math.PI / 2);
    case "cylinder": return new THREE.CylinderGeometry(a, a, 2 * b, 20).rotateX(Math.PI / 2);
  }
  return null;
}

function floorTexture() {
  const c = document.createElement("canvas");
  c.width = c.height = 128;
  const x = c.getContext("2d");
  x.fillStyle = "#9aa5b1"; x.fillRect(0, 0, 128, 128);
  x.fillStyle = "#8793a0"; x.fillRect(0, 0, 64, 64); x.fillRect(64, 64, 64, 64);
  x.strokeStyle = "#6f7b88"; x.lineWidth = 2; x.strokeRect(0, 0, 128, 128);
  const t = new THREE.CanvasTexture(c);
  t.wrapS = t.wrapT = THREE.RepeatWrapping;
  t.repeat.set(40, 40);
  t.colorSpace = THREE.SRGBColorSpace;
  t.anisotropy = 4;
  return t;
}

function rendererName(renderer) {
  try {
    const gl = renderer.getContext(), ext = gl.getExtension("WEBGL_debug_renderer_info");
    return String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  } catch { return ""; }
}

class GLStage {
  constructor(model) {
    this.canvas = document.createElement("canvas");
    this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, antialias: true, alpha: false });
    this.software = /swiftshader|llvmpipe|software/i.test(rendererName(this.renderer));
    if (this.software) { // multisampling on the CPU costs more than it shows
      this.renderer.dispose();
      this.canvas = document.createElement("canvas");
      this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, antialias: false, alpha: false });
    }
    this.renderer.setPixelRatio(1);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xcfd8e3);
    this.scene.fog = new THREE.Fog(0xcfd8e3, 3, 9);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(1, -1.5, 3);
    this.scene.add(sun, sun.target);
    const floor = new THREE.Mesh(new THREE.PlaneGeometry(40, 40),
      new THREE.MeshLambertMaterial({ map: floorTexture() }));
    this.scene.add(floor);
    this.shadow = new THREE.Mesh(new THREE.CircleGeometry(0.16, 32),
      new THREE.MeshBasicMaterial({ color: 0x000000, transparent: true, opacity: 0.22, depthWrite: false }));
    this.shadow.scale.set(1.2, 0.75, 1);
    this.shadow.position.z = 0.001;
    this.scene.add(this.shadow);
    this.bodies = model.bodies.map(() => {
      const o = new THREE.Group();
      this.scene.add(o);
      return o;
    });
    for (const g of model.geoms) {
      const geo = makeGeometry(g);
      if (!geo) continue;
      const color = new THREE.Color().setRGB(g.rgba[0], g.rgba[1], g.rgba[2], THREE.SRGBColorSpace);
      const mesh = new THREE.Mesh(geo, new THREE.MeshStandardMaterial({ color, roughness: 0.6, metalness: 0.05 }));
      mesh.position.set(...g.pos);
      mesh.quaternion.set(g.quat[1], g.quat[2], g.quat[3], g.quat[0]);
      this.bodies[g.body].add(mesh);
    }
    this.camera = new THREE.PerspectiveCamera(40, 1.5, 0.02, 30);
    this.camera.up.copy(UP);
  }
  // Compile the shaders now, on an idle page: in software WebGL the first render stalls the
  // page for seconds, which would otherwise fall on the first preview.
  warm() {
    this.renderer.setSize(64, 48, false);
    this.renderer.compile(this.scene, this.camera);
    this.renderer.render(this.scene, this.camera);
  }
  draw(view, frame) {
    const p = view.poses, nb = p.n_bodies;
    for (let b = 0; b < nb; b++) {
      const i = (frame * nb + b);
      this.bodies[b].position.set(p.pos[3 * i], p.pos[3 * i + 1], p.pos[3 * i + 2]);
      this.bodies[b].quaternion.set(p.quat[4 * i + 1], p.quat[4 * i + 2], p.quat[4 * i + 3], p.quat[4 * i]);
    }
    const base = this.bodies[0].position;
    this.shadow.position.x = base.x; this.shadow.position.y = base.y;
    const w = view.canvas.width, h = view.canvas.height;
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.camera.position.set(base.x + CAM_OFFSET.x, base.y + CAM_OFFSET.y, CAM_OFFSET.z);
    this.camera.lookAt(base.x, base.y, 0.1);
    // The shared canvas only grows; each view renders into its bottom-left corner.
    if (this.canvas.width < w || this.canvas.height < h) {
      this.renderer.setSize(Math.max(w, this.canvas.width), Math.max(h, this.canvas.height), false);
    }
    const H = this.canvas.height;
    this.renderer.setViewport(0, 0, w, h);
    this.renderer.setScissor(0, 0, w, h);
    this.renderer.setScissorTest(true);
    this.renderer.render(this.scene, this.camera);
    view.ctx.drawImage(this.canvas, 0, H - h, w, h, 0, 0, w, h);
  }
}

// A WebGL-free fallback: the same geoms projected with three's maths, painted back to front.
class FlatStage {
  constructor(model) {
    this.software = true;
    this.model = model;
    this.camera = new THREE.PerspectiveCamera(40, 1.5, 0.02, 30);
    this.camera.up.copy(UP);
    this.tmpM = new THREE.Matrix4(); this.tmpQ = new THREE.Quaternion(); this.tmpV = new THREE.Vector3();
    this.geomM = model.geoms.map(g => new THREE.Matrix4().compose(new THREE.Vector3(...g.pos),
      new THREE.Quaternion(g.quat[1], g.quat[2], g.quat[3], g.quat[0]), new THREE.Vector3(1, 1, 1)));
  }
  draw(view, frame) {
    const { ctx, canvas } = view, w = canvas.width, h = canvas.height, p = view.poses, nb = p.n_bodies;
    const bodyM = [];
    for (let b = 0; b < nb; b++) {
      const i = frame * nb + b;
      bodyM.push(new THREE.Matrix4().compose(
        new THREE.Vector3(p.pos[3 * i], p.pos[3 * i + 1], p.pos[3 * i + 2]),
        new THREE.Quaternion(p.quat[4 * i + 1], p.quat[4 * i + 2], p.quat[4 * i + 3], p.quat[4 * i]),
        new THREE.Vector3(1, 1, 1)));
    }
    const bx = p.pos[0], by = p.pos[1];
    const cam = this.camera;
    cam.aspect = w / h; cam.updateProjectionMatrix();
    cam.position.set(bx + CAM_OFFSET.x, by + CAM_OFFSET.y, CAM_OFFSET.z);
    cam.lookAt(bx, by, 0.1); cam.updateMatrixWorld();
    const proj = v => { const q = v.clone().project(cam); return [(q.x + 1) / 2 * w, (1 - q.y) / 2 * h, q.z]; };
    const scale = v => { const d = v.distanceTo(cam.position); return h / (2 * Math.tan(Math.PI * 40 / 360) * d); };
    ctx.fillStyle = "#cfd8e3"; ctx.fillRect(0, 0, w, h);
    ctx.strokeStyle = "#8793a0"; ctx.lineWidth = 1;
    const gx = Math.round(bx * 4) / 4, gy = Math.round(by * 4) / 4;
    for (let k = -12; k <= 12; k++) {
      const s = k / 4;
      for (const [a, b] of [[[gx + s, gy - 3, 0], [gx + s, gy + 3, 0]], [[gx - 3, gy + s, 0], [gx + 3, gy + s, 0]]]) {
        const pa = proj(new THREE.Vector3(...a)), pb = proj(new THREE.Vector3(...b));
        if (pa[2] > 1 || pb[2] > 1) continue;
        ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
      }
    }
    const items = [];
    this.model.geoms.forEach((g, gi) => {
      const m = bodyM[g.body].clone().multiply(this.geomM[gi]);
      const centre = new THREE.Vector3().setFromMatrixPosition(m);
      const col = `rgb(${g.rgba.slice(0, 3).map(c => Math.round(c * 255)).join(",")})`;
      items.push({ depth: centre.distanceTo(cam.position), g, m, centre, col });
    });
    items.sort((a, b) => b.depth - a.depth);
    for (const { g, m, centre, col } of items) {
      ctx.fillStyle = col; ctx.strokeStyle = col;
      if (g.type === "sphere" || g.type === "ellipsoid") {
        const [x, y] = proj(centre);
        ctx.beginPath(); ctx.arc(x, y, Math.max(1, g.size[0] * scale(centre)), 0, 2 * Math.PI); ctx.fill();
      } else if (g.type === "capsule" || g.type === "cylinder") {
        const a = new THREE.Vector3(0, 0, -g.size[1]).applyMatrix4(m), b = new THREE.Vector3(0, 0, g.size[1]).applyMatrix4(m);
        const pa = proj(a), pb = proj(b);
        ctx.lineCap = g.type === "capsule" ? "round" : "butt";
        ctx.lineWidth = Math.max(1, 2 * g.size[0] * scale(centre));
        ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
      } else if (g.type === "box") {
        const [sx, sy, sz] = g.size;
        const corner = (i, j, k) => new THREE.Vector3(i * sx, j * sy, k * sz).applyMatrix4(m);
        const faces = [[[1, -1, -1], [1, 1, -1], [1, 1, 1], [1, -1, 1]], [[-1, -1, -1], [-1, 1, -1], [-1, 1, 1], [-1, -1, 1]],
          [[-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1]], [[-1, -1, -1], [1, -1, -1], [1, -1, 1], [-1, -1, 1]],
          [[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1]]]
          .map(f => f.map(c => corner(...c)));
        faces.sort((fa, fb) => fb.reduce((s, v) => s + v.distanceTo(cam.position), 0) - fa.reduce((s, v) => s + v.distanceTo(cam.position), 0));
        faces.forEach((f, fi) => {
          ctx.beginPath();
          f.map(proj).forEach(([x, y], k) => k ? ctx.lineTo(x, y) : ctx.moveTo(x, y));
          ctx.closePath(); ctx.globalAlpha = 1; ctx.fill();
          ctx.strokeStyle = "rgba(0,0,0,0.25)"; ctx.lineWidth = 1; ctx.stroke();
        });
      }
    }
  }
}

function webglAvailable() {
  try {
    const c = document.createElement("canvas");
    return !!(c.getContext("webgl2") || c.getContext("webgl"));
  } catch { return false; }
}

let stagePromise = null;
function getStage() {
  if (!stagePromise) stagePromise = loadModel().then(model => {
    // ?render=2d forces the fallback (to check it, or for very slow machines)
    if (!/[?&]render=2d\b/.test(location.search) && webglAvailable()) {
      try { return new GLStage(model); } catch (e) { console.warn("WebGL failed, drawing in 2D", e); }
    }
    return new FlatStage(model);
  });
  return stagePromise;
}

export function warmUp() {
  return getStage().then(stage => { if (stage.warm) stage.warm(); });
}

export function renderMode() {
  return stagePromise ? stagePromise.then(s => (s instanceof GLStage ? "webgl" : "2d")) : Promise.resolve("pending");
}

const views = new Set();
let running = false;
// Views scrolled out of sight are not drawn (software WebGL is not free).
const visible = new WeakMap();
const observer = "IntersectionObserver" in window ? new IntersectionObserver(entries => {
  for (const e of entries) visible.set(e.target, e.isIntersecting);
}) : null;

function fitCanvas(canvas) {
  const r = canvas.getBoundingClientRect();
  const w = Math.max(64, Math.round(r.width)), h = Math.max(48, Math.round(r.height));
  if (r.width > 0 && (canvas.width !== w || canvas.height !== h)) { canvas.width = w; canvas.height = h; }
  return r.width > 0 && r.height > 0;
}

// Every view keeps playing while a request runs. The page once paused all drawing during
// requests, to leave the CPU to a simulator on the same machine, and so froze every animation
// for the whole wait. A view is drawn only when its 25 fps frame changes and only while it is
// on screen; while the page waits for the server and WebGL runs in software (no GPU: the
// drawing takes the simulator's CPU), each view is drawn at most every SLOW_MS instead.
const SLOW_MS = 80;
let waiting = false;
export function setWaiting(on) { waiting = !!on; }

function tick(now) {
  if (!views.size) { running = false; return; }
  stagePromise.then(stage => {
    const gap = waiting && stage.software ? SLOW_MS : 0;
    for (const view of views) {
      if (!view.canvas.isConnected) { views.delete(view); continue; }
      if (!view.poses || visible.get(view.canvas) === false || !fitCanvas(view.canvas)) continue;
      const n = view.poses.n_frames;
      // a preview (the first seconds, the rest still being simulated) loops until the rest comes
      const frame = Math.max(0, Math.floor(((now - view.start) / 1000) * view.poses.fps)) % n;
      if (frame === view.frame && !view.dirty) continue;
      if (gap && !view.dirty && now - view.drawnAt < gap) continue;
      view.frame = frame; view.dirty = false; view.drawnAt = now;
      try { stage.draw(view, frame); } catch (e) { console.error(e); }
      view.frames += 1;
      view.canvas.dataset.frame = String(frame);
      view.canvas.dataset.drawn = String(view.frames);
      // moving: a second, different pose is on screen (what a person sees as playing)
      if (view.firstFrame === undefined) view.firstFrame = frame;
      else if (frame !== view.firstFrame && view.resolveMoving) {
        view.resolveMoving(performance.now()); view.resolveMoving = null;
      }
      if (view.onFrame) view.onFrame(frame, n);
    }
  });
  requestAnimationFrame(tick);
}

function viewOf(canvas) {
  for (const v of views) if (v.canvas === canvas) return v;
  return null;
}

// Play a rollout in `canvas`, looping: `source` is its poses URL or the poses themselves (a
// preview sent inline). Returns a handle with stop() and `moving`, a promise of the time
// (performance.now()) a second, different frame was drawn. What was drawn before is cleared
// at once, so a canvas never shows the last rollout while the next one loads.
export async function play(canvas, source, { onFrame, partial = false } = {}) {
  const old = viewOf(canvas);
  if (old) views.delete(old);
  const view = { canvas, ctx: canvas.getContext("2d"), poses: null, start: performance.now(), frame: -1,
    frames: 0, dirty: true, drawnAt: 0, onFrame, url: typeof source === "string" ? source : null };
  view.moving = new Promise(resolve => { view.resolveMoving = resolve; });
  blankCanvas(canvas, view.ctx);
  views.add(view);
  if (observer) observer.observe(canvas);
  await getStage();
  const poses = typeof source === "string" ? await loadPoses(source) : source;
  if (!views.has(view)) return { stop() {}, view, moving: view.moving };  // replaced while loading
  view.poses = poses;
  view.start = performance.now();
  canvas.dataset.rollout = view.url || "preview";
  canvas.dataset.partial = String(!!partial);
  if (!running) { running = true; requestAnimationFrame(tick); }
  return { stop: () => views.delete(view), view, moving: view.moving };
}

function blankCanvas(canvas, ctx) {
  delete canvas.dataset.rollout;
  ctx.fillStyle = "#cfd6df"; ctx.fillRect(0, 0, canvas.width, canvas.height);
}

// The whole rollout of what `canvas` previews now: playback goes on from the frame on screen
// (the preview is that rollout's beginning, so there is no seam).
export async function continueWith(canvas, posesUrl) {
  const poses = await loadPoses(posesUrl);
  const view = viewOf(canvas);
  if (!view || !view.poses) return play(canvas, posesUrl);
  const frame = Math.max(0, view.frame);
  view.poses = poses; view.url = posesUrl; view.dirty = true;
  view.start = performance.now() - (frame / poses.fps) * 1000;
  canvas.dataset.rollout = posesUrl;
  canvas.dataset.partial = "false";
  return { stop: () => views.delete(view), view };
}

export function stop(canvas) {
  const view = viewOf(canvas);
  if (view) views.delete(view);
  blankCanvas(canvas, canvas.getContext("2d"));
}
