#!/usr/bin/env bash
# Time to solution of a 25,000-particle dam break, Droplet DFSPH against SPlisHSPlasH
# 2.19 DFSPH, side by side (issue #13 item 3). Same scene, tolerance (0.1 %), time step
# rule (BK17: 0.4 spacings per step at the largest speed, at most 5 ms), viscosity
# (mu = 1 Pa s, nu = 0.001 m^2/s), particle walls; on 1 and 2 threads. See
# peers/splishsplash/dam_break_speed.py for the scene.
#
# Prints a markdown table; appends the JSON rows to peers/results-dam_break_speed.jsonl.
# Needs: cargo build --release -p droplet-cli, and peers/.venv with pysplishsplash 2.19.0.
# usage: peers/dam_break_speed.sh [THREADS...]   (default: 1 2)
set -euo pipefail
cd "$(dirname "$0")/.."
THREADS=("$@")
[ ${#THREADS[@]} -eq 0 ] && THREADS=(1 2)
DURATION=${DURATION:-1}
OUT=${OUT:-peers/results-dam_break_speed.jsonl}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
cp target/release/droplet "$TMP/droplet"
cat >"$TMP/scene.toml" <<TOML
version = 1
name = "dam break 25k (peers)"
[simulation]
particle_spacing = 0.02
time_step = 1e-3
duration = $DURATION
[material]
viscosity = 1.0
[solver]
pressure = "dfsph"
[boundary]
walls = "particles"
[container]
size = 1.0
[gravity]
mode = "fixed"
vector = [0.0, -9.81, 0.0]
[[fluid]]
shape = "box"
min = [-0.5, -0.5, -0.25]
max = [0.0, 0.3, 0.25]
TOML
for t in "${THREADS[@]}"; do
  echo "threads $t: SPlisHSPlasH ..." >&2
  OMP_NUM_THREADS=$t LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 \
    peers/.venv/bin/python peers/splishsplash/dam_break_speed.py --duration "$DURATION" \
    2>/dev/null | grep '^{' >>"$TMP/rows"
  echo "threads $t: Droplet ..." >&2
  "$TMP/droplet" run "$TMP/scene.toml" --no-frames --threads "$t" --out "$TMP/out$t" >/dev/null 2>&1
  python3 - "$TMP/out$t/summary.json" "$t" >>"$TMP/rows" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(json.dumps({"code": "droplet", "particles": s["particles"], "steps": s["steps"],
                  "simulated": s["simulated_time"], "wall_seconds": s["wall_seconds"],
                  "sim_seconds_per_wall_second": s["simulated_time"] / s["wall_seconds"],
                  "seconds_per_step": s["wall_seconds"] / s["steps"],
                  "max_density_error_pct": 100 * s["max_density_error"],
                  "threads": int(sys.argv[2])}))
PY
done
python3 - "$TMP/rows" "$OUT" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
with open(sys.argv[2], "a") as f:
    for r in rows:
        f.write(json.dumps(r) + "\n")
by = {(r["code"], r["threads"]): r for r in rows}
print("| threads | code | particles | steps | wall (s) | sim s / wall s | ms / step |")
print("|---|---|---|---|---|---|---|")
for t in sorted({r["threads"] for r in rows}):
    for code in ("splishsplash", "droplet"):
        r = by.get((code, t))
        if r:
            print(f"| {t} | {code} | {r['particles']} | {r['steps']} | {r['wall_seconds']:.1f} "
                  f"| {r['sim_seconds_per_wall_second']:.3f} | {1000 * r['seconds_per_step']:.1f} |")
    s, d = by.get(("splishsplash", t)), by.get(("droplet", t))
    if s and d:
        print(f"| {t} | ratio | | | | {d['sim_seconds_per_wall_second'] / s['sim_seconds_per_wall_second']:.2f} x "
              f"| {s['seconds_per_step'] / d['seconds_per_step']:.2f} x faster per step |")
EOF
