#!/usr/bin/env bash
# Viewer tests: unit tests of the stream reader (vitest) and browser tests of the page
# against the real server (headless Chromium via playwright-core).
# Usage: bash viewer/test.sh   (from anywhere; needs cargo, node >= 20.19, npm)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"

step() { printf '\n== %s\n' "$*"; }

# (a) Chromium from Debian, never a downloaded browser.
if [ ! -x /usr/bin/chromium ]; then
  step "installing chromium (apt-get)"
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  $sudo apt-get update
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y chromium
fi

cd "$here"
# (b) dependencies exactly as locked, (c) the page; scripts/test.sh did both already
# (DROPLET_VIEWER_BUILT=1) so that droplet embeds the page.
if [ "${DROPLET_VIEWER_BUILT:-0}" != "1" ]; then
  step "npm ci"
  npm ci --no-audit --no-fund
  step "npm run build"
  npm run build
fi

# (d) unit tests (the reader against the Rust writer's golden frames)
step "npm test (vitest)"
npm test

# (e) the server, then the browser tests
step "cargo build --release -p droplet-view --example serve"
(cd "$repo" && cargo build --release -p droplet-view --example serve)
step "npm run test:browser (playwright-core + /usr/bin/chromium)"
mkdir -p "$here/test-artifacts"
DROPLET_SERVE_BIN="${CARGO_TARGET_DIR:-$repo/target}/release/examples/serve" timeout 600 npm run test:browser
step "viewer tests passed; screenshots and server log in viewer/test-artifacts/"
