// Browser tests of `droplet view`: the built page in headless Chromium (playwright-core,
// the system's /usr/bin/chromium) against the release `serve` example.
//
// Run through `bash viewer/test.sh`, or `npm run test:browser` after
// `npm run build` and `cargo build --release -p droplet-view --example serve`.
// Screenshots and the server log go to viewer/test-artifacts/.
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { mkdirSync, mkdtempSync, rmSync, writeFileSync, createWriteStream } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { after, before, test } from 'node:test';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import WebSocket from 'ws';

const here = dirname(fileURLToPath(import.meta.url));
const viewerDir = resolve(here, '../..');
const repo = resolve(viewerDir, '..');
const artifacts = join(viewerDir, 'test-artifacts');
const serveBin = process.env.DROPLET_SERVE_BIN ?? join(repo, 'target/release/examples/serve');
const chromiumPath = process.env.CHROMIUM ?? '/usr/bin/chromium';

// A ball of ~1800 particles in mid-air in a 2 m box: it takes ~0.54 s of simulated time to
// reach the floor, long enough to measure its fall. What counts is wall time: the server
// steps as fast as it can, and at 4e-4 s per step a faster engine (3.5e6 particle-steps/s,
// ~0.8 s simulated per second) brought the ball to the floor while the gravity-off test was
// still measuring it coast (CI saw 2.1 m/s^2 from the floor's push). At 1e-4 s the fall
// takes ~3 s of wall time on one thread.
const SCENE = `
version = 1
name = "browser test: ball in mid-air"
[simulation]
particle_spacing = 0.02
time_step = 1e-4
[material]
viscosity = 0.5
[container]
size = 2.0
restitution = 0.3
[gravity]
mode = "fixed"
vector = [0.0, -9.81, 0.0]
[[fluid]]
shape = "sphere"
center = [0.0, 0.6, 0.0]
radius = 0.15
`;
const START_Y = 0.6;

let server;
let serverExit = null;
let url;
let context;
let page;
let work;

/** Polls `probe` until it returns a truthy value; fails with `message` (a string, or an
 * async function that gives one at the timeout) after `ms`. */
async function waitFor(probe, message, ms = 15000, every = 50) {
  const deadline = Date.now() + ms;
  let last;
  for (;;) {
    last = await probe();
    if (last) return last;
    if (Date.now() > deadline) {
      const what = typeof message === 'function' ? await message() : message;
      throw new Error(`timed out after ${ms} ms: ${what}`);
    }
    await new Promise((r) => setTimeout(r, every));
  }
}

const droplet = (expr) => page.evaluate(`(() => { const d = window.__droplet; return ${expr}; })()`);
const state = () => droplet('d.state');
const assertServerAlive = () =>
  assert.equal(serverExit, null, `the server exited (${serverExit}); see test-artifacts/server.log`);

/** Least-squares fit of y = a t^2 / 2 + b t + c; returns { a, b }. */
function fitQuadratic(samples) {
  const t0 = samples[0].t;
  const s = [0, 0, 0, 0, 0];
  const r = [0, 0, 0];
  for (const { t: tt, y } of samples) {
    const t = tt - t0;
    for (let k = 0; k < 5; k++) s[k] += t ** k;
    for (let k = 0; k < 3; k++) r[k] += y * t ** k;
  }
  // Normal equations for [c, b, a/2].
  const m = [
    [s[0], s[1], s[2], r[0]],
    [s[1], s[2], s[3], r[1]],
    [s[2], s[3], s[4], r[2]],
  ];
  for (let i = 0; i < 3; i++) {
    for (let j = i + 1; j < 3; j++) {
      const f = m[j][i] / m[i][i];
      for (let k = i; k < 4; k++) m[j][k] -= f * m[i][k];
    }
  }
  const x = [0, 0, 0];
  for (let i = 2; i >= 0; i--) {
    let v = m[i][3];
    for (let k = i + 1; k < 3; k++) v -= m[i][k] * x[k];
    x[i] = v / m[i][i];
  }
  return { a: 2 * x[2], b: x[1] };
}

/** Centre-of-mass samples (t, y) of states that satisfy `accept`, taken after `fromIndex`
 * in the page's state history, until `n` samples spanning `span` s of simulated time. */
async function collect(fromLength, accept, n = 6, span = 0.05) {
  return waitFor(
    async () => {
      const h = await droplet('d.history');
      const picked = h.slice(fromLength).filter(accept);
      const unique = picked.filter((p, i) => i === 0 || p.time > picked[i - 1].time);
      if (unique.length >= n && unique[unique.length - 1].time - unique[0].time >= span) {
        return unique.map((p) => ({ t: p.time, y: p.com[1], step: p.step }));
      }
      return null;
    },
    `collecting ${n} centre-of-mass samples`,
    20000,
  );
}

before(async () => {
  mkdirSync(artifacts, { recursive: true });
  work = mkdtempSync(join(tmpdir(), 'droplet-view-browser-'));
  const scene = join(work, 'ball.toml');
  writeFileSync(scene, SCENE);
  const log = createWriteStream(join(artifacts, 'server.log'));
  server = spawn(serveBin, [scene, '--port', '0', '--threads', '1'], {
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  server.on('error', (e) => {
    serverExit = `spawn failed: ${e.message} (build it: cargo build --release -p droplet-view --example serve)`;
  });
  server.on('exit', (code, signal) => (serverExit = `code ${code}, signal ${signal}`));
  server.stderr.pipe(log);
  let out = '';
  server.stdout.on('data', (d) => {
    out += d;
    log.write(d);
  });
  url = await waitFor(
    () => {
      if (serverExit) throw new Error(`server did not start: ${serverExit}`);
      return /droplet view: (http:\/\/127\.0\.0\.1:\d+\/)/.exec(out)?.[1];
    },
    'the server to print "droplet view: http://127.0.0.1:PORT/"',
    30000,
  );
  context = await chromium.launchPersistentContext(join(work, 'profile'), {
    executablePath: chromiumPath,
    headless: true,
    viewport: { width: 1000, height: 700 },
    args: [
      '--headless',
      '--no-sandbox',
      '--disable-gpu',
      '--disable-quic',
      '--no-first-run',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
      '--enable-unsafe-swiftshader',
    ],
  });
  page = context.pages()[0] ?? (await context.newPage());
  page.on('pageerror', (e) => console.error('page error:', e.message));
  page.on('console', (m) => m.type() === 'error' && console.error('page console:', m.text()));
});

after(async () => {
  await context?.close().catch(() => {});
  if (server && serverExit === null) {
    server.kill('SIGINT');
    await waitFor(() => serverExit !== null, 'the server to exit on Ctrl-C', 5000).catch(() =>
      server.kill('SIGKILL'),
    );
  }
  if (work) rmSync(work, { recursive: true, force: true });
});

test('the page loads and draws blue particles in the box', { timeout: 60000 }, async () => {
  await page.goto(url);
  await waitFor(() => droplet('d.connected'), 'the page to connect to /ws');
  const frame = await waitFor(
    () => droplet('d.framesReceived > 3 && d.lastFrame && d.lastFrame.count > 0 && d.lastFrame'),
    'particle frames to arrive',
  );
  const s = await waitFor(state, 'a state message');
  assert.equal(frame.count, s.particles);
  assert.ok(s.particles > 1000, `the test scene has ${s.particles} particles`);
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(artifacts, 'loaded.png') });
  // Count blue-ish pixels of the WebGL canvas inside the box's projected rectangle.
  const { blue, area } = await page.evaluate(() => {
    const d = window.__droplet;
    const gl = document.querySelector('#view canvas');
    const [x0, y0, x1, y1] = d.boxRect();
    const c = document.createElement('canvas');
    c.width = gl.clientWidth;
    c.height = gl.clientHeight;
    const ctx = c.getContext('2d');
    ctx.drawImage(gl, 0, 0, c.width, c.height);
    const left = Math.max(0, Math.floor(x0));
    const top = Math.max(0, Math.floor(y0));
    const w = Math.min(c.width, Math.ceil(x1)) - left;
    const h = Math.min(c.height, Math.ceil(y1)) - top;
    const px = ctx.getImageData(left, top, w, h).data;
    let blue = 0;
    for (let i = 0; i < px.length; i += 4) {
      const [r, g, b] = [px[i], px[i + 1], px[i + 2]];
      if (b > 60 && b > 1.4 * r && b > g) blue++;
    }
    return { blue, area: w * h };
  });
  assert.ok(area > 10000, `the box covers ${area} pixels`);
  assert.ok(blue > 400, `only ${blue} blue-ish pixels inside the box (see test-artifacts/loaded.png)`);
  console.log(`  ${blue} blue-ish pixels in the box region (${area} pixels)`);
});

test('switching gravity off in the UI is seen by the server and the fall stops accelerating', { timeout: 90000 }, async () => {
  // Start from rest at the top.
  await page.click('#reset');
  await waitFor(async () => (await state())?.step < 2000 && (await state()).gravity.mode === 'fixed', 'reset');
  let mark = (await droplet('d.history.length'));
  const gen = (await state()).generation;
  const falling = await collect(mark, (h) => h.generation === gen && h.mode === 'fixed');
  const before = fitQuadratic(falling);
  assert.ok(
    before.a < -7 && before.a > -12.5,
    `with gravity the centre of mass should accelerate at about -9.81 m/s^2, got ${before.a.toFixed(2)}`,
  );

  await page.click('#gravity-off');
  const off = await waitFor(async () => {
    const s = await state();
    return s?.gravity.mode === 'off' && s;
  }, 'the server to report gravity mode "off" after clicking the control');
  assert.deepEqual(off.gravity.vector, [0, 0, 0]);
  assert.ok(await page.$eval('#gravity-off', (b) => b.classList.contains('active')));
  mark = await droplet('d.history.length');
  const coasting = await collect(mark, (h) => h.generation === gen && h.mode === 'off');
  const after = fitQuadratic(coasting);
  // The floor is at -1 m; the ball (radius 0.15 m) must still be in the air.
  assert.ok(
    coasting.every((p) => p.y > -0.8),
    `the ball reached the floor while coasting (centre at ${coasting.at(-1).y.toFixed(3)} m): the measurement is void`,
  );
  await page.screenshot({ path: join(artifacts, 'gravity-off.png') });
  assert.ok(
    Math.abs(after.a) < 1.5,
    `without gravity the centre of mass should stop accelerating, got ${after.a.toFixed(2)} m/s^2 (before: ${before.a.toFixed(2)})`,
  );
  console.log(`  com acceleration ${before.a.toFixed(2)} -> ${after.a.toFixed(2)} m/s^2; vy ${after.b.toFixed(3)} m/s`);

  // From rest without gravity the blob does not fall at all.
  await page.click('#pause');
  await waitFor(async () => (await state())?.paused, 'pause');
  await page.click('#reset');
  await waitFor(async () => (await state())?.generation > gen, 'reset while paused');
  await page.click('#gravity-off');
  await waitFor(async () => (await state())?.gravity.mode === 'off', 'gravity off after reset');
  const gen2 = (await state()).generation;
  mark = await droplet('d.history.length');
  await page.click('#pause'); // now labelled "resume"
  const still = await collect(mark, (h) => h.generation === gen2 && h.mode === 'off' && !h.paused);
  const rest = fitQuadratic(still);
  const drop = still[0].y - still[still.length - 1].y;
  assert.ok(
    Math.abs(rest.b) < 0.05 && Math.abs(drop) < 0.005,
    `without gravity the ball at rest should stay put: vy ${rest.b.toFixed(3)} m/s, dropped ${drop.toFixed(4)} m`,
  );
  console.log(`  at rest without gravity: vy ${rest.b.toFixed(4)} m/s over ${(still.at(-1).t - still[0].t).toFixed(3)} s`);
});

const angle = (q) => 2 * Math.acos(Math.min(1, Math.abs(q[3])));
function angleBetween(p, q) {
  const dot = Math.abs(p[0] * q[0] + p[1] * q[1] + p[2] * q[2] + p[3] * q[3]);
  return 2 * Math.acos(Math.min(1, dot));
}

test('arrow keys and Shift+drag rotate the box on the server', { timeout: 60000 }, async () => {
  const q0 = (await state()).box.quaternion;
  await page.focus('#view canvas');
  for (let i = 0; i < 3; i++) {
    await page.keyboard.press('ArrowRight');
    await page.waitForTimeout(60);
  }
  const q1 = await waitFor(async () => {
    const q = (await state()).box.quaternion;
    return angleBetween(q, q0) > 0.2 && q;
  }, 'the server box orientation to change after 3 x ArrowRight (15 degrees)');
  const keyAngle = angleBetween(q1, q0);
  assert.ok(Math.abs(keyAngle - (15 * Math.PI) / 180) < 0.02, `3 key presses turned ${keyAngle} rad`);

  const [x0, y0, x1, y1] = await droplet('d.boxRect()');
  const cx = (x0 + x1) / 2;
  const cy = (y0 + y1) / 2;
  await page.mouse.move(cx, cy);
  await page.keyboard.down('Shift');
  await page.mouse.down();
  for (let i = 1; i <= 10; i++) await page.mouse.move(cx + 10 * i, cy + 3 * i);
  await page.mouse.up();
  await page.keyboard.up('Shift');
  const q2 = await waitFor(async () => {
    const q = (await state()).box.quaternion;
    return angleBetween(q, q1) > 0.5 && q;
  }, 'the server box orientation to change after a Shift+drag of 100 px');
  await page.screenshot({ path: join(artifacts, 'rotated.png') });
  console.log(`  box turned ${keyAngle.toFixed(3)} rad by keys, then ${angleBetween(q2, q1).toFixed(3)} rad by dragging`);
});

test('"follow camera" gravity points down the screen', { timeout: 30000 }, async () => {
  await page.click('#gravity-camera');
  await waitFor(async () => (await state())?.gravity.mode === 'camera', 'the server to report gravity mode "camera"');
  // The page sends camera_up every animation frame; the next states carry it.
  let last;
  await waitFor(
    async () => {
      const g = (await state()).gravity.vector;
      const up = await droplet('d.cameraUp()');
      last = { g, up };
      return Math.hypot(g[0] + 9.81 * up[0], g[1] + 9.81 * up[1], g[2] + 9.81 * up[2]) < 0.05;
    },
    'gravity to become -9.81 x the camera up vector',
  ).catch((e) => {
    throw new Error(`${e.message}; last gravity ${last?.g}, camera up ${last?.up}`);
  });
});

test('reset restores the initial state', { timeout: 60000 }, async () => {
  const s0 = await state();
  assert.ok(angle(s0.box.quaternion) > 0.2, 'the box is still rotated from the previous test');
  assert.ok(s0.step > 50, `the simulation has run (${s0.step} steps)`);
  const mark = await droplet('d.history.length');
  await page.keyboard.press('r');
  const first = await waitFor(async () => {
    const h = await droplet('d.history');
    return h.slice(mark).find((x) => x.generation > s0.generation);
  }, 'a state after the R key reset');
  const s = await state();
  // The server sends each client the latest state and drops the ones it missed, so a page
  // on a loaded machine may first see the reset simulation some steps in (50 seen once).
  // At 1e-4 s per step, 400 steps drop the ball 8 mm, which the centre-of-mass check
  // below still accepts; that check is what tells a reset from a run that went on.
  assert.ok(first.step <= 400, `the first state after reset should be near step 0, got ${first.step}`);
  assert.ok(Math.abs(first.com[1] - START_Y) < 0.01, `com y back at ${START_Y}: ${first.com[1]}`);
  assert.ok(Math.abs(first.com[0]) < 0.01 && Math.abs(first.com[2]) < 0.01, `com x, z back at 0: ${first.com}`);
  assert.ok(angle(s.box.quaternion) < 1e-4, `box upright again: ${s.box.quaternion}`);
  assert.equal(s.gravity.mode, 'fixed', "the scene's gravity is restored");
  await page.screenshot({ path: join(artifacts, 'reset.png') });
});

test('the G key steps through the gravity modes in the order of the Rust enum', { timeout: 60000 }, async () => {
  // GRAVITY_MODES (generated from droplet's GravityModeName): fixed, off, camera.
  const next = { fixed: 'off', off: 'camera', camera: 'fixed' };
  await page.focus('#view canvas');
  let mode = (await state()).gravity.mode;
  for (let i = 0; i < 3; i++) {
    await page.keyboard.press('g');
    const want = next[mode];
    await waitFor(async () => (await state())?.gravity.mode === want, `gravity mode "${want}" after G`);
    assert.ok(await page.$eval(`[data-mode="${want}"]`, (b) => b.classList.contains('active')));
    mode = want;
  }
  await page.click('#gravity-fixed');
  await waitFor(async () => (await state())?.gravity.mode === 'fixed', 'gravity fixed again');
});

test('bad control messages from a raw WebSocket client leave the server streaming', { timeout: 60000 }, async () => {
  const wsUrl = url.replace(/^http/, 'ws') + 'ws';
  const client = new WebSocket(wsUrl);
  const messages = [];
  let binaries = 0;
  client.on('message', (data, isBinary) => {
    if (isBinary) binaries++;
    else messages.push(JSON.parse(String(data)));
  });
  await new Promise((ok, fail) => {
    client.once('open', ok);
    client.once('error', fail);
  });
  const bad = [
    'this is not json',
    '{"type":"explode"}',
    '{"type":"params","stiffness":"soft"}',
    '{"type":"params","time_step":-1}',
    JSON.stringify({ type: 'pause', padding: 'x'.repeat(70 * 1024) }),
  ];
  for (const m of bad) client.send(m);
  client.send(Buffer.from([1, 2, 3, 4]));
  await waitFor(
    () => messages.filter((m) => m.type === 'error').length >= bad.length + 1,
    `an error reply for each of the ${bad.length + 1} bad messages`,
  );
  const errors = messages.filter((m) => m.type === 'error').map((m) => m.message);
  assert.ok(errors.some((e) => /unknown variant/.test(e)), errors.join('\n'));
  assert.ok(errors.some((e) => /limit/.test(e)), errors.join('\n'));
  const seen = binaries;
  await waitFor(() => binaries > seen + 3, 'frames to keep coming to the raw client after the bad messages');
  client.terminate(); // an abrupt close, like a killed tab
  const pageFrames = await droplet('d.framesReceived');
  await waitFor(async () => (await droplet('d.framesReceived')) > pageFrames + 5, 'the page to keep receiving frames');
  assertServerAlive();
  const s = await state();
  assert.ok(!s.paused, 'the oversized "pause" was not applied');
});

/** Pixel statistics of the canvas: background-coloured, near-white and blue-ish pixels
 * inside the disc (cx, cy, r), and near-white pixels inside the disc of radius r2. */
async function canvasStats(cx, cy, r, r2) {
  return page.evaluate(
    ([cx, cy, r, r2]) => {
      const gl = document.querySelector('#view canvas');
      const rect = gl.getBoundingClientRect();
      const c = document.createElement('canvas');
      c.width = gl.clientWidth;
      c.height = gl.clientHeight;
      const ctx = c.getContext('2d');
      ctx.drawImage(gl, 0, 0, c.width, c.height);
      const px = ctx.getImageData(0, 0, c.width, c.height).data;
      // The clear colour 0x1b1c1f.
      const bg = [0x1b, 0x1c, 0x1f];
      let inside = 0, background = 0, blue = 0, white = 0;
      for (let y = Math.floor(cy - r2); y <= Math.ceil(cy + r2); y++) {
        for (let x = Math.floor(cx - r2); x <= Math.ceil(cx + r2); x++) {
          const lx = Math.round(x - rect.left), ly = Math.round(y - rect.top);
          if (lx < 0 || ly < 0 || lx >= c.width || ly >= c.height) continue;
          const d2 = (x - cx) ** 2 + (y - cy) ** 2;
          if (d2 > r2 * r2) continue;
          const i = 4 * (ly * c.width + lx);
          const [R, G, B] = [px[i], px[i + 1], px[i + 2]];
          if (R > 225 && G > 225 && B > 225) white++;
          if (d2 > r * r) continue;
          inside++;
          if (Math.abs(R - bg[0]) < 8 && Math.abs(G - bg[1]) < 8 && Math.abs(B - bg[2]) < 8) background++;
          if (B > R && B > 60) blue++;
        }
      }
      return { inside, background, blue, white };
    },
    [cx, cy, r, r2],
  );
}

test('surface mode draws a continuous body of water with highlights, and the controls still work', { timeout: 150000 }, async () => {
  // A ball at rest in mid-air: pause, reset, gravity off, resume.
  const gen = (await state()).generation;
  if (!(await state()).paused) await page.click('#pause');
  await waitFor(async () => (await state())?.paused, 'pause');
  await page.click('#reset');
  await waitFor(async () => (await state())?.generation > gen, 'reset');
  await page.click('#gravity-off');
  await waitFor(async () => (await state())?.gravity.mode === 'off', 'gravity off');
  await page.click('#pause'); // "resume"
  await waitFor(async () => !(await state())?.paused, 'resume');
  await page.evaluate(() => window.__droplet.setRenderMode('spheres'));
  const com = (await state()).center_of_mass;
  await page.evaluate((c) => window.__droplet.frameCamera(c, 1.1), com);
  await page.waitForTimeout(400);

  // The fluid's screen disc: centroid of the projected particles and the median
  // distance of the particles from it (a projected ball's median radius is ~0.8 R).
  const disc = async () => {
    const pts = await droplet('d.particlesOnScreen()');
    const cx = pts.reduce((s, p) => s + p[0], 0) / pts.length;
    const cy = pts.reduce((s, p) => s + p[1], 0) / pts.length;
    const d = pts.map((p) => Math.hypot(p[0] - cx, p[1] - cy)).sort((a, b) => a - b);
    return { cx, cy, median: d[Math.floor(d.length / 2)], max: d[d.length - 1], n: pts.length };
  };
  let g = await disc();
  assert.ok(g.n > 1000 && g.max > 60, `the ball should fill part of the view: ${JSON.stringify(g)}`);
  const spheres = await canvasStats(g.cx, g.cy, g.median, g.max * 1.2);
  await page.screenshot({ path: join(artifacts, 'spheres.png') });

  await page.selectOption('#render-mode', 'surface');
  assert.equal(await droplet('d.renderMode()'), 'surface');
  await page.waitForTimeout(600);
  g = await disc();
  const surface = await canvasStats(g.cx, g.cy, g.median, g.max * 1.2);
  await page.screenshot({ path: join(artifacts, 'surface.png') });
  console.log(`  spheres: ${JSON.stringify(spheres)}; surface: ${JSON.stringify(surface)} (disc r ${g.median.toFixed(0)} px)`);
  assert.ok(surface.inside > 5000, `the fluid disc covers ${surface.inside} pixels`);
  assert.equal(surface.background, 0, `background shows through the water surface at ${surface.background} pixels (see surface.png)`);
  assert.ok(surface.blue > 0.6 * surface.inside, `the water should look blue: ${surface.blue} of ${surface.inside}`);
  assert.ok(surface.white >= 10, `specular highlights: only ${surface.white} near-white pixels (see surface.png)`);

  // Frame rate in surface mode (software rendering in headless Chromium).
  await page.waitForTimeout(1500);
  const fps = await droplet('d.fps');
  console.log(`  surface mode: ${fps.toFixed(1)} page frames/s (SwiftShader, ${g.n} particles, depth targets at ${await droplet('d.fluidResolution()')} x the canvas)`);
  assert.ok(fps > 1, `surface mode renders (${fps} fps)`);

  // The box still turns and gravity still changes while the surface is drawn. Software
  // rendering of the surface can take the page's main thread for seconds per frame on a
  // loaded 2-core host (the page handles a state message between frames), so these waits
  // allow 40 s, and a timeout says whether the control left the page.
  const slow = 40000;
  const sent = async () => `${await droplet('d.controlsSent')} controls sent, ${(await droplet('d.fps')).toFixed(2)} page frames/s`;
  const q0 = (await state()).box.quaternion;
  await page.focus('#view canvas');
  await page.keyboard.press('ArrowRight');
  await waitFor(async () => angleBetween((await state()).box.quaternion, q0) > 0.05, 'the box to turn in surface mode', slow);
  const before = await droplet('d.controlsSent');
  await page.click('#gravity-fixed');
  await waitFor(async () => (await state())?.gravity.mode === 'fixed',
    async () => `gravity fixed in surface mode (${before} controls sent before the click; now ${await sent()})`, slow);
  await page.waitForTimeout(500);
  await page.screenshot({ path: join(artifacts, 'surface-rotated.png') });

  // The W key switches back to spheres.
  await page.keyboard.press('w');
  assert.equal(await droplet('d.renderMode()'), 'spheres');
});

test('colour "surface" streams the surface flags, for both surface tension methods', { timeout: 60000 }, async () => {
  await page.selectOption('#color', 'surface');
  await waitFor(async () => (await state())?.color === 'surface', 'the server to report colour "surface"');
  await waitFor(() => droplet('d.lastFrame && d.lastAttributeKind === 3'), 'a frame with attribute kind 3');
  await page.waitForTimeout(300);
  await page.screenshot({ path: join(artifacts, 'surface-colour.png') });

  // The surface tension method switched live from the panel: the server reports it and
  // keeps streaming surface flags, now those of the classifier.
  await page.selectOption('#surface_tension_method', 'zorilla2020');
  await waitFor(async () => (await state())?.params.surface_tension_method === 'zorilla2020', 'the server to report method "zorilla2020"');
  const step0 = (await state()).step;
  await waitFor(async () => (await state()).step > step0 + 5, 'steps with the classified method');
  await waitFor(() => droplet('d.lastFrame && d.lastAttributeKind === 3'), 'a surface-flag frame with the classified method');
  await page.screenshot({ path: join(artifacts, 'surface-colour-zorilla2020.png') });
  await page.selectOption('#surface_tension_method', 'color_field');
  await waitFor(async () => (await state())?.params.surface_tension_method === 'color_field', 'the server to report method "color_field"');
  await page.selectOption('#color', 'none');
});

test('the speed menu paces the simulation, and max unpaces it', { timeout: 60000 }, async () => {
  assert.equal((await state()).speed, null, 'the test server runs unpaced');
  await page.selectOption('#speed', '0.25');
  await waitFor(async () => (await state())?.speed === 0.25, 'the server to report speed 0.25');
  // sim_rate is the server's own average over ~0.5 s: wait for two fresh ones.
  await new Promise((r) => setTimeout(r, 1500));
  const paced = (await state()).sim_rate;
  assert.ok(paced > 0.1 && paced <= 0.3, `sim rate ${paced} at speed 0.25`);
  assert.match(await page.textContent('#sim-rate'), /of 0\.25×/);
  await page.selectOption('#speed', 'max');
  await waitFor(async () => (await state())?.speed === null, 'the server to report unpaced');
});

test('a scene with obstacles draws them, and they turn with the box', { timeout: 60000 }, async () => {
  await page.selectOption('#scene', 'pour_onto_obstacles');
  await waitFor(async () => (await state())?.scene === 'pour_onto_obstacles', 'the obstacle scene to load');
  await waitFor(async () => (await droplet('d.obstacles')).length === 3, 'three obstacles in the geometry message');
  assert.deepEqual(await droplet('d.obstacles'), ['sphere', 'mesh', 'cylinder']);
  await page.waitForTimeout(500);
  await page.screenshot({ path: join(artifacts, 'obstacles.png') });
  await page.selectOption('#scene', 'default');
  await waitFor(async () => (await droplet('d.obstacles')).length === 0, 'no obstacles in the default scene');
});
