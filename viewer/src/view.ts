// The 3D view: renderer, camera and orbit controls, the particles, the box and its
// obstacles. Knows three.js, not the socket or the panel.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { FluidRenderer } from './fluid';
import { Particles } from './particles';
import type { GeometryMessage, Vec3 } from './protocol';
import type { Frame } from './stream';

/** How the fluid is drawn: impostor spheres, or the screen-space water surface. */
export type RenderMode = 'spheres' | 'surface';

export class View {
  readonly container: HTMLElement;
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  readonly camera = new THREE.PerspectiveCamera(45, 1, 0.01, 100);
  readonly controls: OrbitControls;
  readonly particles = new Particles();
  readonly fluid: FluidRenderer;
  /** The box's edges (a unit cube scaled and turned to the box's pose). */
  readonly boxLines: THREE.LineSegments;
  /** Obstacles, in the box's frame: the group follows the box's position and orientation. */
  readonly obstacles = new THREE.Group();
  private readonly obstacleMaterial = new THREE.MeshStandardMaterial({
    color: 0x9a8f80,
    roughness: 0.85,
    metalness: 0,
  });
  /** The box pose the camera was last fitted to. */
  private cameraFittedFor = '';
  private readonly up = new THREE.Vector3();

  constructor(container: HTMLElement) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    this.renderer.setClearColor(0x1b1c1f);
    container.appendChild(this.renderer.domElement);
    this.renderer.domElement.tabIndex = 0;

    this.camera.position.set(0.9, 0.7, 2.4);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this.controls.dampingFactor = 0.15;

    this.scene.add(this.particles.points);
    this.fluid = new FluidRenderer(this.renderer);

    this.boxLines = new THREE.LineSegments(
      new THREE.EdgesGeometry(new THREE.BoxGeometry(1, 1, 1)),
      new THREE.LineBasicMaterial({ color: 0xb8bcc6 }),
    );
    this.scene.add(this.boxLines);
    this.boxLines.add(new THREE.AxesHelper(0.15));

    this.scene.add(this.obstacles);
    this.scene.add(new THREE.HemisphereLight(0xdde6f0, 0x303238, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.4);
    sun.position.set(1, 2, 1.5);
    this.scene.add(sun);
  }

  /** Fits the drawing buffer and the camera to the container. */
  resize() {
    const w = this.container.clientWidth || window.innerWidth;
    const h = this.container.clientHeight || window.innerHeight;
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = `${w}px`;
    this.renderer.domElement.style.height = `${h}px`;
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.particles.setViewport(h * this.renderer.getPixelRatio(), this.camera.fov);
  }

  /** Replaces the obstacles with those of a geometry message. */
  setGeometry(g: GeometryMessage) {
    for (const child of [...this.obstacles.children]) {
      this.obstacles.remove(child);
      (child as THREE.Mesh).geometry.dispose();
    }
    for (const s of g.solids) {
      let geometry: THREE.BufferGeometry;
      const mesh = new THREE.Mesh();
      switch (s.shape) {
        case 'box':
          geometry = new THREE.BoxGeometry(2 * s.half_extents[0], 2 * s.half_extents[1], 2 * s.half_extents[2]);
          mesh.position.set(...s.center);
          break;
        case 'sphere':
          geometry = new THREE.SphereGeometry(s.radius, 48, 24);
          mesh.position.set(...s.center);
          break;
        case 'cylinder':
          geometry = new THREE.CylinderGeometry(s.radius, s.radius, 2 * s.half_height, 48);
          mesh.position.set(...s.center);
          // three.js cylinders stand along y.
          mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), new THREE.Vector3(...s.axis).normalize());
          break;
        case 'mesh': {
          geometry = new THREE.BufferGeometry();
          geometry.setAttribute('position', new THREE.Float32BufferAttribute(s.vertices.flat(), 3));
          geometry.setIndex(s.triangles.flat());
          geometry.computeVertexNormals();
          break;
        }
      }
      mesh.geometry = geometry;
      mesh.material = this.obstacleMaterial;
      this.obstacles.add(mesh);
    }
  }

  /** Draws a decoded frame: the particles, the box and the obstacles in its pose. */
  showFrame(f: Frame) {
    this.particles.update(f);
    this.boxLines.position.set(...f.boxCenter);
    this.boxLines.quaternion.set(...f.boxQuaternion);
    this.boxLines.scale.setScalar(2 * f.boxHalfSize);
    this.obstacles.position.set(...f.boxCenter);
    this.obstacles.quaternion.set(...f.boxQuaternion);
  }

  /** Frames the box once per scene, box centre and size (`scene` names the scene). */
  fitCamera(scene: string | undefined, center: Vec3, halfSize: number) {
    const key = `${scene}:${center}:${halfSize}`;
    if (key === this.cameraFittedFor) return;
    this.cameraFittedFor = key;
    const target = new THREE.Vector3(...center);
    const direction = this.camera.position.clone().sub(this.controls.target).normalize();
    this.controls.target.copy(target);
    this.camera.position.copy(target).addScaledVector(direction, halfSize * 5.2);
    this.camera.near = halfSize * 0.02;
    this.camera.far = halfSize * 50;
    this.camera.updateProjectionMatrix();
  }

  /** Points the camera at `center` from `distance` along its current direction. */
  frameCamera(center: Vec3, distance: number) {
    const direction = this.camera.position.clone().sub(this.controls.target).normalize();
    this.controls.target.set(...center);
    this.camera.position.copy(this.controls.target).addScaledVector(direction, distance);
    this.controls.update();
  }

  /** The camera's up vector in world space (what camera gravity mode sends). */
  cameraUp(): Vec3 {
    const up = this.up.set(0, 1, 0).applyQuaternion(this.camera.quaternion);
    return [up.x, up.y, up.z];
  }

  /** Draws the scene, the fluid as spheres or as a water surface. */
  render(mode: RenderMode) {
    if (mode === 'surface') {
      const p = this.particles;
      this.fluid.render(this.scene, p.points, this.camera, { radius: p.radius, scale: p.scale }, p.bounds);
    } else {
      this.renderer.render(this.scene, this.camera);
    }
  }

  /** Projected particles of the last frame in CSS pixels: [x, y] pairs. */
  particlesOnScreen(): number[][] {
    const rect = this.renderer.domElement.getBoundingClientRect();
    const out: number[][] = [];
    const p = new THREE.Vector3();
    const a = this.particles.positions;
    for (let i = 0; i < this.particles.count; i++) {
      p.set(a[3 * i], a[3 * i + 1], a[3 * i + 2]).project(this.camera);
      out.push([rect.left + ((p.x + 1) / 2) * rect.width, rect.top + ((1 - p.y) / 2) * rect.height]);
    }
    return out;
  }

  /** The box's projected bounding rectangle in CSS pixels: [x0, y0, x1, y1]. */
  boxRect(): [number, number, number, number] {
    const rect = this.renderer.domElement.getBoundingClientRect();
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    for (let i = 0; i < 8; i++) {
      const p = new THREE.Vector3(i & 1 ? 0.5 : -0.5, i & 2 ? 0.5 : -0.5, i & 4 ? 0.5 : -0.5);
      p.applyMatrix4(this.boxLines.matrixWorld).project(this.camera);
      const x = rect.left + ((p.x + 1) / 2) * rect.width;
      const y = rect.top + ((1 - p.y) / 2) * rect.height;
      x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
    return [x0, y0, x1, y1];
  }
}
