#!/usr/bin/env bash
# Behaviour checksums for refactors (issue #12, item 9): the last frame of four short runs
# (seed method, WCSPH, DFSPH with particle walls and obstacles, Akinci surface tension) and
# the physics figures of `droplet validate --quick` (timings stripped). Run before and after a
# change that must preserve behaviour and diff the two outputs:
#   ./scripts/checksums.sh > /tmp/before.txt   ...change...   ./scripts/checksums.sh > /tmp/after.txt
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p droplet-cli
bin=target/release/droplet
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
run() { # name scene steps [extra toml] [sed expression]
  local name=$1 scene=$2 steps=$3 extra=${4:-} edit=${5:-}
  local dir=$work/$name
  mkdir -p "$dir"
  sed "s#meshes/#$PWD/scenes/meshes/#; $edit" "scenes/$scene.toml" > "$dir/scene.toml"
  printf '%b\n' "$extra" >> "$dir/scene.toml"
  "$bin" run "$dir/scene.toml" --steps "$steps" --every "$steps" --out "$dir/out" --threads 2 >/dev/null 2>&1
  local last
  last=$(ls "$dir"/out/frame_*.ply | sort | tail -1)
  echo "$name $(basename "$last") $(sha256sum < "$last" | cut -c1-16)"
}
run seed default 300
run wcsph dam_break 300 '[solver]\npressure = "wcsph"'
run dfsph pour_onto_obstacles 300
run akinci zero_gravity_blob 200
run color_field zero_gravity_blob 200 '' 's/"akinci2013"/"color_field"/'
run zorilla zero_gravity_blob 100 '' 's/"akinci2013"/"zorilla2020_conserving"/'
"$bin" validate --quick --out "$work/validation" --threads 2 >/dev/null 2>&1
python3 - "$work/validation/results.json" <<'PY'
import json, sys
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if "wall" not in k and "second" not in k and "time_s" not in k}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v
import hashlib
data = strip(json.load(open(sys.argv[1])))
print("validate-quick", hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16])
PY
