#!/usr/bin/env bash
# The whole test suite, exactly as CI runs it (.ci/run calls this script).
# Installs what the tests need (Chromium, npm packages) on a fresh machine.
set -euo pipefail
cd "$(dirname "$0")/.."

# --long: the long forms of the reliability tests (10^5 steps per solver in a spinning
# box, a one-minute soak of the viewer server, 20,000 fuzzed scenes); see docs/reliability.md.
if [ "${1:-}" = "--long" ]; then
  export DROPLET_LONG_STEPS=100000 DROPLET_SOAK_SECONDS=60 DROPLET_FUZZ_CASES=20000
fi

echo "== system packages: a Vulkan driver for the GPU backend's parity tests (Mesa's lavapipe runs"
echo "   wgpu compute on the CPU), Chromium for the viewer's browser tests, OpenMPI and libclang for"
echo "   the decomposed runs (feature mpi), with one apt-get update"
packages=()
if ! ls /usr/share/vulkan/icd.d/lvp_icd.*.json > /dev/null 2>&1; then packages+=(mesa-vulkan-drivers); fi
if [ ! -x /usr/bin/chromium ]; then packages+=(chromium); fi
for package in libopenmpi-dev openmpi-bin libclang-dev; do
  if ! dpkg -s "$package" > /dev/null 2>&1; then packages+=("$package"); fi
done
if [ ${#packages[@]} -gt 0 ]; then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  $sudo apt-get update
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y "${packages[@]}"
fi
# The GPU tests (crates/droplet-gpu/tests/parity.rs) then fail instead of skipping when no
# adapter is found. Mesa's window-system probe wants a runtime directory (harmless noise
# "XDG_RUNTIME_DIR is invalid" without one).
export DROPLET_REQUIRE_GPU_ADAPTER=1
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"

echo "== the viewer page (droplet embeds viewer/dist when it is compiled: build the page first)"
npm --prefix viewer ci --no-audit --no-fund
npm --prefix viewer run build
# The tests of `droplet view` (crates/droplet-cli/tests/view.rs) then insist on the real
# page, and viewer/test.sh need not build it again.
export DROPLET_REQUIRE_PAGE=1 DROPLET_VIEWER_BUILT=1

echo "== format and lints"
python3 scripts/module_cycles.py > /dev/null
cargo fmt --all -- --check
cargo clippy --release --workspace --all-targets -- -D warnings

echo "== Rust tests (release: the physics tests run small scenes for real)"
cargo test --release --workspace

echo "== MPI: droplet built with --features mpi; mpirun -n 2 and -n 3 against one process"
# The mpi-enabled binary replaces target/release/droplet; without mpirun it runs as one
# process, bit for bit as the default build, so the steps below can use it.
cargo clippy --release -p droplet-mpi -p droplet-cli --features droplet-cli/mpi --all-targets -- -D warnings
cargo build --release -p droplet-cli --features mpi
cargo test --release -p droplet-mpi -p droplet-cli --features droplet-cli/mpi --lib --test mpi --test cli

echo "== outputs read back with the readers of ParaView, Blender and Houdini users (Python vtk, plyfile, usd-core, a BGEO reader)"
if [ ! -x target/pyenv/bin/python ]; then
  python3 -m venv target/pyenv
fi
target/pyenv/bin/pip install -q -r tests/python/requirements.txt
target/pyenv/bin/python tests/python/readback.py "${CARGO_TARGET_DIR:-target}/release/droplet"

echo "== Python package: built by pip (maturin), installed in a fresh venv, pytest"
# Recreated every run so that the install is really from scratch; the build reuses the
# cargo target directory. The install command is the README's.
rm -rf target/pkgenv
python3 -m venv target/pkgenv
target/pkgenv/bin/pip install -q -r crates/droplet-py/tests/requirements.txt
target/pkgenv/bin/pip install -q ./crates/droplet-py
(cd crates/droplet-py/tests && ../../../target/pkgenv/bin/python -m pytest -q -W error)

if [ "${DROPLET_TEST_BLENDER:-0}" = "1" ]; then
  echo "== optional: the mesh sequence imported into Blender (bpy from PyPI, ~370 MB)"
  if [ ! -x target/bpyenv/bin/python ]; then
    python3 -m venv target/bpyenv
  fi
  target/bpyenv/bin/pip install -q -r tests/python/requirements-blender.txt
  target/bpyenv/bin/python tests/python/blender_import.py "${CARGO_TARGET_DIR:-target}/release/droplet"
fi

if [ -f viewer/test.sh ]; then
  echo "== viewer: unit tests and browser tests"
  bash viewer/test.sh
fi
echo "== all tests passed"
