// The 3-D view of a job's hull: translucent faces, vertices coloured by
// order of discovery, the initial point and the pad marked, metric axes
// (North, West, Up), orbit controls, and picking of vertices.
//
// Scene coordinates are the pad frame itself (x north, y west, z up, m);
// the camera's up is +z.

import * as THREE from 'three';
import { OrbitControls } from '/assets/vendor/OrbitControls.js';
import { viridis, niceRange, niceTicks, tickLabel, bounds3, el, viridisGradient, includesOrigin } from './util.js';

const BACKGROUND = 0xf4f6f9;
const FACE = 0x5b8db8;
const EDGE = 0x2c5d86;
const INITIAL = 0xd9480f;
const PAD = 0x3b4452;
const GRID = 0xc9d1dc;
const AXIS = 0x4a5563;

/**
 * Labels are HTML elements over the canvas, placed at their projected
 * points after each render: crisp at any zoom, no textures to upload.
 */
class LabelLayer {
  constructor(container) {
    this.node = el('div', { class: 'hull-labels', 'aria-hidden': 'true' });
    container.append(this.node);
    this.groups = new Map();
    this.v = new THREE.Vector3();
  }

  /** Adds a label to `group`; `align`: center, left (text starts at the point) or right. */
  add(group, text, [x, y, z], { cls = '', align = 'center' } = {}) {
    const node = el('span', { class: `hl ${cls} hl-${align}` }, text);
    this.node.append(node);
    if (!this.groups.has(group)) this.groups.set(group, []);
    this.groups.get(group).push({ node, pos: new THREE.Vector3(x, y, z) });
    return node;
  }

  clear(group) {
    for (const l of this.groups.get(group) || []) l.node.remove();
    this.groups.delete(group);
  }

  place(camera, w, h) {
    const v = this.v;
    for (const labels of this.groups.values()) {
      for (const l of labels) {
        v.copy(l.pos).project(camera);
        const visible = v.z > -1 && v.z < 1 && Math.abs(v.x) < 1.2 && Math.abs(v.y) < 1.2;
        l.node.style.visibility = visible ? '' : 'hidden';
        if (visible) l.node.style.transform = `translate(${((v.x + 1) / 2 * w).toFixed(1)}px, ${((1 - v.y) / 2 * h).toFixed(1)}px)`;
      }
    }
  }
}

// One WebGL context for the page's lifetime: job pages come and go, the
// renderer (and its canvas) moves between them.
let theRenderer = null;
function sharedRenderer() {
  if (!theRenderer) {
    const opts = { antialias: true, preserveDrawingBuffer: true };
    theRenderer = new THREE.WebGLRenderer(opts);
    theRenderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    theRenderer.setClearColor(BACKGROUND, 1);
    theRenderer.domElement.className = 'hull-canvas';
    theRenderer.domElement.setAttribute('aria-label', '3-D view of the hull');
  }
  return theRenderer;
}

function disposeTree(obj) {
  obj.traverse((o) => {
    o.geometry?.dispose();
    const mats = Array.isArray(o.material) ? o.material : o.material ? [o.material] : [];
    for (const m of mats) if (m !== lineMaterial) { m.map?.dispose(); m.dispose(); }
  });
}

export class HullView {
  /**
   * @param {HTMLElement} container the #hull3d element
   * @param {{onSelect?: (pid:number) => void}} opts
   */
  constructor(container, { onSelect } = {}) {
    this.container = container;
    container.hullView = this; // for a console or a test to look at
    this.onSelect = onSelect;
    this.vertices = [];       // [{pid, point}]
    this.facets = [];
    this.maxPid = 0;
    this.selectedPid = null;
    this.initialPoint = null;
    this.box = null;          // {min, max} of the axes
    this.userMoved = false;
    this.drawnWithFaces = false;
    this.disposed = false;

    const renderer = sharedRenderer();
    this.renderer = renderer;
    container.append(renderer.domElement);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(BACKGROUND);
    this.camera = new THREE.PerspectiveCamera(35, 1, 1, 1e7);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(-3000, -3000, 2000);
    this.scene.add(this.camera);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8a94a3, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(0.4, 0.8, 1);
    this.camera.add(sun); // lit from the viewer's side, whatever the orbit

    this.axes = new THREE.Group();
    this.hull = new THREE.Group();
    this.markers = new THREE.Group();
    this.scene.add(this.axes, this.hull, this.markers);

    this.controls = new OrbitControls(this.camera, renderer.domElement);
    this.controls.enableDamping = false;
    this.controls.screenSpacePanning = true;
    this.controls.addEventListener('change', () => this.render());
    this.controls.addEventListener('start', () => { this.userMoved = true; });

    this.raycaster = new THREE.Raycaster();
    this.pointer = new THREE.Vector2();
    this.tip = el('div', { class: 'hull-tip', hidden: true });
    this.legend = el('div', { class: 'hull-legend' });
    const reset = el('button', { type: 'button', class: 'hull-reset small', title: 'Frame the hull again' }, 'reset view');
    reset.addEventListener('click', () => { this.userMoved = false; this.frame(); this.render(); });
    this.labels = new LabelLayer(container);
    this.empty = el('div', { class: 'hull-empty', hidden: true }, 'No accepted points yet.');
    container.append(this.tip, this.legend, reset, this.empty);
    this.buildLegend();

    this.onPointerDown = (e) => { this.down = { x: e.clientX, y: e.clientY }; };
    this.onPointerUp = (e) => {
      if (!this.down || e.button !== 0) return;
      const moved = Math.hypot(e.clientX - this.down.x, e.clientY - this.down.y);
      this.down = null;
      if (moved > 4) return;
      const pid = this.pick(e);
      if (pid !== null) this.onSelect?.(pid);
    };
    this.onPointerMove = (e) => {
      if (e.buttons) { this.tip.hidden = true; return; }
      const pid = this.pick(e);
      renderer.domElement.style.cursor = pid === null ? '' : 'pointer';
      if (pid === null) { this.tip.hidden = true; return; }
      const v = this.vertices.find((q) => q.pid === pid);
      const r = container.getBoundingClientRect();
      this.tip.textContent = `pid ${pid}  N ${v.point[0].toFixed(0)}  W ${v.point[1].toFixed(0)}  U ${v.point[2].toFixed(0)} m`;
      this.tip.style.left = `${e.clientX - r.left + 12}px`;
      this.tip.style.top = `${e.clientY - r.top + 12}px`;
      this.tip.hidden = false;
    };
    this.onPointerLeave = () => { this.tip.hidden = true; };
    const c = renderer.domElement;
    c.addEventListener('pointerdown', this.onPointerDown);
    c.addEventListener('pointerup', this.onPointerUp);
    c.addEventListener('pointermove', this.onPointerMove);
    c.addEventListener('pointerleave', this.onPointerLeave);

    this.ready = this.warmUp();
    this.resizeObserver = new ResizeObserver(() => this.resize());
    this.resizeObserver.observe(container);
    this.resize(false);
  }

  /**
   * Compiles the scene's three shader programs (faces, instanced markers,
   * lines) before there is anything to draw, in parallel where the
   * browser can (KHR_parallel_shader_compile): with software GL the
   * first render's compiles are most of its cost.
   */
  warmUp() {
    const proto = new THREE.Group();
    const tri = new THREE.BufferGeometry();
    tri.setAttribute('position', new THREE.Float32BufferAttribute([0, 0, 0, 1, 0, 0, 0, 1, 0], 3));
    tri.computeVertexNormals();
    proto.add(new THREE.Mesh(tri, new THREE.MeshLambertMaterial({
      color: FACE, transparent: true, opacity: 0.2, side: THREE.FrontSide, depthWrite: false,
    })));
    const inst = new THREE.InstancedMesh(tri, new THREE.MeshLambertMaterial({ color: 0xffffff }), 1);
    inst.setColorAt(0, new THREE.Color(1, 1, 1));
    proto.add(inst);
    proto.add(lines([0, 0, 0, 1, 1, 1], GRID, 1));
    this.proto = proto; // kept: its materials hold the programs until the hull's take them
    this.scene.add(proto);
    const done = () => { this.scene.remove(proto); };
    try {
      // Without the extension, compile() only queues the compiles (three
      // checks them lazily, on first use): they still run meanwhile.
      if (this.renderer.extensions.has('KHR_parallel_shader_compile')) {
        return this.renderer.compileAsync(this.scene, this.camera).then(done, done);
      }
      this.renderer.compile(this.scene, this.camera);
    } catch { /* drawn anyway */ }
    done();
    return Promise.resolve();
  }

  buildLegend() {
    this.legend.replaceChildren(
      el('div', { class: 'legend-title' }, 'order of discovery'),
      el('div', { class: 'legend-bar', style: `background: ${viridisGradient()}` }),
      el('div', { class: 'legend-ends' },
        el('span', {}, 'pid 0'), el('span', { class: 'legend-max' }, `pid ${this.maxPid}`)),
      el('div', { class: 'legend-keys' },
        el('span', {}, el('i', { class: 'key-initial' }), 'initial point (pid 0)'),
        el('span', {}, el('i', { class: 'key-pad' }), 'pad'),
        el('span', {}, el('i', { class: 'key-selected' }), 'selected')),
    );
  }

  resize(render = true) {
    if (this.disposed) return;
    const w = Math.max(50, this.container.clientWidth);
    const h = Math.max(50, this.container.clientHeight);
    this.renderer.setSize(w, h, true);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.width = w;
    this.height = h;
    if (render) this.render();
  }

  render() {
    if (this.disposed) return;
    this.renderer.render(this.scene, this.camera);
    this.labels.place(this.camera, this.width, this.height);
    if (this.facets.length && this.hull.children.length) this.drawnWithFaces = true;
  }

  /** The point of pid 0 when it is not a hull vertex (it is marked anyway). */
  setInitialPoint(point) {
    this.initialPoint = point;
    this.rebuildMarkers();
    this.render();
  }

  /** Draws a hull answer (GET /v1/jobs/{id}/hull). */
  setHull(hull) {
    this.vertices = hull.vertices || [];
    this.facets = hull.facets || [];
    this.maxPid = Math.max(0, (hull.points || 1) - 1, ...this.vertices.map((v) => v.pid));
    this.legend.querySelector('.legend-max').textContent = `pid ${this.maxPid}`;
    this.empty.hidden = this.vertices.length > 0;
    this.empty.textContent = this.vertices.length ? '' : 'No accepted points yet.';

    const pts = this.vertices.map((v) => v.point);
    if (this.initialPoint) pts.push(this.initialPoint);
    const box = this.axesBox(pts);
    const grew = !this.box || box.withPad !== this.box.withPad
      || box.min.some((v, k) => v !== this.box.min[k]) || box.max.some((v, k) => v !== this.box.max[k]);
    if (grew) {
      this.box = box;
      this.rebuildAxes();
    }
    this.rebuildHull();
    this.rebuildMarkers();
    if (grew && !this.userMoved) this.frame();
    this.render();
  }

  /** The axes' box: the points and the pad, out to round values. */
  axesBox(pts) {
    const withPad = includesOrigin(pts);
    const b = bounds3(withPad ? pts.concat([[0, 0, 0]]) : pts);
    const size = Math.max(1, ...[0, 1, 2].map((k) => b.max[k] - b.min[k]));
    const min = [], max = [], count = [];
    for (let k = 0; k < 3; k++) {
      let lo = b.min[k], hi = b.max[k];
      if (hi - lo < size * 0.05) { lo -= size * 0.025; hi += size * 0.025; }
      // Fewer ticks on a short axis, so that its labels do not collide.
      const n = Math.min(k === 2 ? 5 : 6, Math.max(2, Math.round(6 * (hi - lo) / size)));
      const [a, z] = niceRange(lo, hi, n);
      min.push(a); max.push(z); count.push(n);
    }
    return { min, max, count, size, withPad };
  }

  rebuildAxes() {
    disposeTree(this.axes);
    this.axes.clear();
    const { min, max } = this.box;
    const size = Math.max(...[0, 1, 2].map((k) => max[k] - min[k]));
    this.size = size;
    const ticks = [0, 1, 2].map((k) => niceTicks(min[k], max[k], this.box.count[k]));
    const z0 = min[2];

    // Ground grid at the bottom of the box, on the tick values.
    const grid = [];
    for (const x of ticks[0].ticks) grid.push(x, min[1], z0, x, max[1], z0);
    for (const y of ticks[1].ticks) grid.push(min[0], y, z0, max[0], y, z0);
    this.axes.add(lines(grid, GRID, 0.9));

    // The box's edges, faint, for depth.
    const [x0, y0] = min, [x1, y1, z1] = max;
    const box = [
      x0, y0, z1, x1, y0, z1, x1, y0, z1, x1, y1, z1, x1, y1, z1, x0, y1, z1, x0, y1, z1, x0, y0, z1,
      x0, y0, z0, x0, y0, z1, x1, y0, z0, x1, y0, z1, x1, y1, z0, x1, y1, z1,
      x0, y0, z0, x1, y0, z0, x1, y0, z0, x1, y1, z0, x1, y1, z0, x0, y1, z0, x0, y1, z0, x0, y0, z0,
    ];
    this.axes.add(lines(box, GRID, 0.55));

    // The three labelled axes: North along the near south edge, West along
    // the near east edge, Up at the back-left corner.
    const t = size * 0.018;
    const axis = [
      x0, y0, z0, x1, y0, z0,
      x0, y0, z0, x0, y1, z0,
      x0, y1, z0, x0, y1, z1,
    ];
    for (const x of ticks[0].ticks) axis.push(x, y0, z0, x, y0 - t, z0);
    for (const y of ticks[1].ticks) axis.push(x0, y, z0, x0 - t, y, z0);
    for (const z of ticks[2].ticks) axis.push(x0, y1, z, x0 - t, y1 + t, z);
    this.axes.add(lines(axis, AXIS, 1));

    const off = size * 0.06;
    this.labels.clear('axes');
    const label = (text, x, y, z, opts = {}) => this.labels.add('axes', text, [x, y, z], opts);
    for (const x of ticks[0].ticks) label(tickLabel(x, ticks[0].step), x, y0 - off, z0);
    // Corners: West's first label would sit on North's first, Up's lowest
    // on West's last.
    const eps = 1e-9 * size;
    for (const y of ticks[1].ticks) if (y > y0 + eps) label(tickLabel(y, ticks[1].step), x0 - off, y, z0);
    for (const z of ticks[2].ticks) if (z > z0 + eps) label(tickLabel(z, ticks[2].step), x0 - off * 0.8, y1 + off * 0.8, z);
    const title = { cls: 'hl-title' };
    label('North [m]', (x0 + x1) / 2, y0 - off * 2.3, z0, title);
    label('West [m]', x0 - off * 2.3, (y0 + y1) / 2, z0, title);
    label('Up [m]', x0, y1 + off * 0.8, z1 + off * 0.9, title);
  }

  rebuildHull() {
    disposeTree(this.hull);
    this.hull.clear();
    const byPid = new Map(this.vertices.map((v) => [v.pid, v.point]));
    if (this.facets.length) {
      const pos = new Float32Array(this.facets.length * 9);
      let i = 0;
      for (const f of this.facets) {
        for (const pid of f) {
          const p = byPid.get(pid) || [0, 0, 0];
          pos[i++] = p[0]; pos[i++] = p[1]; pos[i++] = p[2];
        }
      }
      const geom = new THREE.BufferGeometry();
      geom.setAttribute('position', new THREE.BufferAttribute(pos, 3));
      geom.computeVertexNormals();
      // The inside, as its own front faces (winding reversed): the same
      // shader program as the outside, drawn first.
      const rev = new Float32Array(pos.length);
      for (let t = 0; t < pos.length; t += 9) {
        rev.set(pos.subarray(t, t + 3), t);
        rev.set(pos.subarray(t + 6, t + 9), t + 3);
        rev.set(pos.subarray(t + 3, t + 6), t + 6);
      }
      const inner = new THREE.BufferGeometry();
      inner.setAttribute('position', new THREE.BufferAttribute(rev, 3));
      inner.computeVertexNormals();
      const faceMaterial = (opacity) => new THREE.MeshLambertMaterial({
        color: FACE, transparent: true, opacity, side: THREE.FrontSide, depthWrite: false,
      });
      const back = new THREE.Mesh(inner, faceMaterial(0.16));
      const front = new THREE.Mesh(geom, faceMaterial(0.26));
      back.renderOrder = 1;
      front.renderOrder = 3;
      const edges = lineObject(new THREE.EdgesGeometry(geom, 1), EDGE, 0.45);
      edges.renderOrder = 4;
      this.hull.add(back, front, edges);
    }

    // Vertices: one instanced sphere each, coloured by pid.
    const n = this.vertices.length;
    this.spheres = null;
    this.pids = this.vertices.map((v) => v.pid);
    if (!n) return;
    const r = (this.size || 1000) * 0.008;
    this.sphereRadius = r;
    const sphere = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 14, 10), new THREE.MeshLambertMaterial({ color: 0xffffff }), n);
    const m = new THREE.Matrix4();
    const color = new THREE.Color();
    const denom = Math.max(1, this.maxPid);
    this.vertices.forEach((v, k) => {
      m.makeScale(r, r, r).setPosition(v.point[0], v.point[1], v.point[2]);
      sphere.setMatrixAt(k, m);
      const [cr, cg, cb] = viridis(v.pid / denom);
      sphere.setColorAt(k, color.setRGB(cr, cg, cb, THREE.SRGBColorSpace));
    });
    sphere.instanceMatrix.needsUpdate = true;
    if (sphere.instanceColor) sphere.instanceColor.needsUpdate = true;
    sphere.computeBoundingSphere();
    sphere.renderOrder = 2;
    this.spheres = sphere;
    this.hull.add(sphere);
  }

  rebuildMarkers() {
    disposeTree(this.markers);
    this.markers.clear();
    this.labels.clear('markers');
    const size = this.size || 1000;
    // The pad: two rings and a cross on the ground, with its name.
    const pad = [];
    const circle = (r) => {
      for (let k = 0; k < 48; k++) {
        const a = (k / 48) * 2 * Math.PI, b = ((k + 1) / 48) * 2 * Math.PI;
        pad.push(r * Math.cos(a), r * Math.sin(a), 0, r * Math.cos(b), r * Math.sin(b), 0);
      }
    };
    circle(size * 0.02);
    circle(size * 0.034);
    const c = size * 0.02;
    pad.push(-c, 0, 0, c, 0, 0, 0, -c, 0, 0, c, 0);
    this.labels.add('markers', 'pad', [0, 0, size * 0.05], { cls: 'hl-pad' });
    this.markers.add(lines(pad, PAD, 1));
    if (this.box && !this.box.withPad) {
      // The pad is far below or beside the hull: a pole from it up to the
      // box's floor shows where it is.
      const z0 = this.box.min[2];
      this.markers.add(lines([0, 0, 0, 0, 0, z0], PAD, 0.5));
      this.labels.add('markers', `pad (0, 0, 0) · ${(Math.hypot(...this.boxGap()) / 1000).toFixed(1)} km`, [0, 0, z0], { cls: 'hl-pad-far', align: 'left' });
    }

    // The initial point: an orange octahedron (instanced like the spheres,
    // so that it shares their shader program).
    const v0 = this.vertices.find((v) => v.pid === 0);
    const p0 = v0 ? v0.point : this.initialPoint;
    if (p0) {
      const s = (this.sphereRadius || size * 0.008) * 2.4;
      const oct = new THREE.InstancedMesh(new THREE.OctahedronGeometry(s), new THREE.MeshLambertMaterial({ color: 0xffffff }), 1);
      oct.setMatrixAt(0, new THREE.Matrix4().makeTranslation(p0[0], p0[1], p0[2]));
      oct.setColorAt(0, new THREE.Color(INITIAL));
      const wire = lineObject(new THREE.EdgesGeometry(new THREE.OctahedronGeometry(s * 1.02)), 0x7a2806, 1);
      wire.position.set(p0[0], p0[1], p0[2]);
      this.labels.add('markers', 'initial', [p0[0], p0[1], p0[2]], { cls: 'hl-initial', align: 'left' });
      this.markers.add(oct, wire);
    }

    // The selected vertex: a ring on screen.
    if (this.selectedPid !== null) {
      const v = this.vertices.find((q) => q.pid === this.selectedPid);
      if (v) {
        this.labels.add('markers', '', v.point, { cls: 'hl-ring' });
        this.labels.add('markers', `pid ${v.pid}`, v.point, { cls: 'hl-selected', align: 'left' });
      }
    }
  }

  /** From the pad to the nearest point of the axes box, m per axis. */
  boxGap() {
    const { min, max } = this.box;
    return [0, 1, 2].map((k) => (min[k] > 0 ? min[k] : max[k] < 0 ? -max[k] : 0));
  }

  select(pid) {
    this.selectedPid = pid;
    this.rebuildMarkers();
    this.render();
  }

  /** Puts the whole axes box in view from the south-east, above. */
  frame() {
    if (!this.box) return;
    const { min, max } = this.box;
    const c = new THREE.Vector3((min[0] + max[0]) / 2, (min[1] + max[1]) / 2, (min[2] + max[2]) / 2);
    const radius = 0.5 * Math.hypot(max[0] - min[0], max[1] - min[1], max[2] - min[2]);
    const fov = THREE.MathUtils.degToRad(this.camera.fov);
    const fovH = 2 * Math.atan(Math.tan(fov / 2) * this.camera.aspect);
    let dist = radius / Math.tan(Math.min(fov, fovH) / 2);
    const dir = new THREE.Vector3(-1, -1.2, 0.75).normalize();
    const corners = [];
    for (const x of [min[0], max[0]]) for (const y of [min[1], max[1]]) for (const z of [min[2], max[2]]) corners.push(new THREE.Vector3(x, y, z));
    const v = new THREE.Vector3();
    const place = () => {
      this.camera.position.copy(c).addScaledVector(dir, dist);
      this.camera.near = Math.max(0.01, dist / 1000);
      this.camera.far = dist * 20;
      this.camera.lookAt(c);
      this.camera.updateProjectionMatrix();
      this.camera.updateMatrixWorld();
    };
    // The box's corners, and the labels around it, inside ~85% of the view.
    for (let i = 0; i < 6; i++) {
      place();
      let m = 0;
      for (const p of corners) {
        v.copy(p).project(this.camera);
        m = Math.max(m, Math.abs(v.x), Math.abs(v.y));
      }
      if (Math.abs(m - 0.82) < 0.02) break;
      dist *= 0.35 + 0.65 * (m / 0.82);
    }
    place();
    this.controls.target.copy(c);
    this.controls.minDistance = radius * 0.05;
    this.controls.maxDistance = dist * 8;
    this.controls.update();
  }

  /** The pid of the vertex under the pointer: raycast, else nearest within 8 px. */
  pick(e) {
    if (!this.spheres || !this.vertices.length) return null;
    const rect = this.renderer.domElement.getBoundingClientRect();
    this.pointer.set(((e.clientX - rect.left) / rect.width) * 2 - 1, -((e.clientY - rect.top) / rect.height) * 2 + 1);
    this.raycaster.setFromCamera(this.pointer, this.camera);
    const hits = this.raycaster.intersectObject(this.spheres, false);
    if (hits.length && hits[0].instanceId !== undefined) return this.pids[hits[0].instanceId];
    let best = null, bestD = 8;
    const v = new THREE.Vector3();
    for (const q of this.vertices) {
      v.set(q.point[0], q.point[1], q.point[2]).project(this.camera);
      if (v.z > 1) continue;
      const px = (v.x + 1) / 2 * rect.width, py = (1 - v.y) / 2 * rect.height;
      const d = Math.hypot(px - (e.clientX - rect.left), py - (e.clientY - rect.top));
      if (d < bestD) { bestD = d; best = q.pid; }
    }
    return best;
  }

  dispose() {
    if (this.disposed) return;
    this.disposed = true;
    this.resizeObserver.disconnect();
    this.controls.dispose();
    disposeTree(this.scene);
    const c = this.renderer.domElement;
    c.removeEventListener('pointerdown', this.onPointerDown);
    c.removeEventListener('pointerup', this.onPointerUp);
    c.removeEventListener('pointermove', this.onPointerMove);
    c.removeEventListener('pointerleave', this.onPointerLeave);
    c.style.cursor = '';
    c.remove();
    this.labels.node.remove();
  }
}

/** Line segments in one colour, faded toward the background by `opacity`. */
function lines(coords, color, opacity) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(coords, 3));
  return lineObject(g, color, opacity);
}

// Every line shares one material (and so one shader program): the
// colour is per vertex, already blended with the background.
let lineMaterial = null;
function lineObject(geometry, color, opacity) {
  const c = new THREE.Color(color).lerp(new THREE.Color(BACKGROUND), 1 - opacity);
  const n = geometry.getAttribute('position').count;
  const colors = new Float32Array(n * 3);
  for (let i = 0; i < n; i++) colors.set([c.r, c.g, c.b], i * 3);
  geometry.setAttribute('color', new THREE.BufferAttribute(colors, 3));
  if (!lineMaterial) lineMaterial = new THREE.LineBasicMaterial({ vertexColors: true });
  return new THREE.LineSegments(geometry, lineMaterial);
}
