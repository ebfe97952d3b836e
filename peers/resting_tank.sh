#!/usr/bin/env bash
# The resting layer of issue #13 in Droplet and SPlisHSPlasH, side by side.
#
# Scene (crates/droplet/examples/resting_tank.rs, peers/splishsplash/resting_tank.py):
# closed 0.5 m box centred at the origin, water in x, z in [-0.23, 0.23], y in
# [-0.25, 0.01] on a 0.02 m cell-centre lattice (6,877 particles), h = 0.04 m, particle
# walls, DFSPH with 0.1 % tolerances, fixed 1 ms step, 2 s, gravity -9.81 m/s^2 along y.
# For each kinematic viscosity NU (SPlisHSPlasH "Standard viscosity", fluid and walls)
# Droplet runs with the dynamic viscosity MU = 1000 NU (its walls default to the same).
#
# Prints a markdown table of the state at the end, one of the r.m.s. speed split into the
# flow's and the particles' own (SCALES=1 of the example, scales() of the peer driver), and
# one of the own motion by region (top 4 cm, near a wall, bulk); appends every JSON line (samples
# every 0.25 s, SPlisHSPlasH's summary) to peers/results-resting_tank.jsonl (ignored), tagged with "run".
#
# Needs: cargo build --release -p droplet --example resting_tank, and peers/.venv with
# pysplishsplash (python3 -m venv peers/.venv && peers/.venv/bin/pip install
# pysplishsplash==2.19.0).
#
# FILLED=1 runs the same water filling the box from wall to wall (x, z in [-0.25, 0.25],
# y in [-0.25, -0.03], 25 x 11 x 25 = 6,875 particles): the issue's block has a 3 cm gap to
# each side wall and slumps into it at the start, so its first second is a small dam break.
#
# DT=5e-4 runs both codes at half the issue's fixed step (default 1e-3 s).
#
# usage: [FILLED=1] [DT=S] peers/resting_tank.sh [NU...]   (default: 0 0.001 0.01)
set -euo pipefail
cd "$(dirname "$0")/.."
NUS=("$@")
[ ${#NUS[@]} -eq 0 ] && NUS=(0 0.001 0.01)
DURATION=${DURATION:-2}
DT=${DT:-1e-3}
FILLED=${FILLED:-0}
FILLED_FLAG=()
[ "$FILLED" = 1 ] && FILLED_FLAG=(--filled)
DROPLET=${DROPLET:-./target/release/examples/resting_tank}
OUT=${OUT:-peers/results-resting_tank.jsonl}
RUN=$(date -u +%Y-%m-%dT%H:%M:%SZ)
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
# Run a copy: a rebuild during the run must not change the Droplet rows half-way.
cp "$DROPLET" "$TMP/resting_tank"
BUILD=$(sha256sum "$TMP/resting_tank" | cut -c1-12)

# Droplet's lines "... t 0.25 rms R max M mean_rho_err E% max_err C% ... com_y Y" as JSON
# (max_err counts compression only: max(rho/rho_0 - 1, 0)).
droplet_json() { # nu mu build
  python3 -c '
import json, sys
nu, mu, build, filled = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
dt = float(sys.argv[5])
for line in sys.stdin:
    w = line.split()
    if "t" not in w or "rms" not in w:
        continue
    get = lambda key: float(w[w.index(key) + 1].rstrip("%"))
    print(json.dumps({"code": "droplet", "nu": nu, "mu": mu, "t": get("t"),
                      "rms": get("rms"), "max": get("max"),
                      "mean_rho_err_pct": get("mean_rho_err"),
                      "rms_flow": get("flow") if "flow" in w else None,
                      "rms_own": get("own") if "own" in w else None,
                      **{k: get(k) for k in ("own_top", "own_wall", "own_bulk") if k in w},
                      **{"n_" + k[4:]: int(w[w.index(k) + 2].strip("()"))
                         for k in ("own_top", "own_wall", "own_bulk") if k in w},
                      "max_rho_err_pct": get("max_err"), "com_y": get("com_y"),
                      "build_sha256": build, "filled": filled, "dt": dt}))
' "$1" "$2" "$3" "$FILLED" "$DT"
}

for nu in "${NUS[@]}"; do
  mu=$(python3 -c "print(1000 * $nu)")
  echo "nu = $nu m^2/s (mu = $mu Pa s): SPlisHSPlasH ..." >&2
  OMP_NUM_THREADS=2 LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 \
    peers/.venv/bin/python peers/splishsplash/resting_tank.py \
    --nu "$nu" --duration $DURATION --dt $DT "${FILLED_FLAG[@]}" 2>/dev/null | grep '^{' >>"$TMP/rows"
  echo "nu = $nu m^2/s (mu = $mu Pa s): Droplet ..." >&2
  SCALES=1 FILLED=$FILLED "$TMP/resting_tank" dfsph "$mu" $DT $DURATION | droplet_json "$nu" "$mu" "$BUILD" >>"$TMP/rows"
done

python3 - "$TMP/rows" "$OUT" "$RUN" "$DURATION" "$DT" <<'EOF'
import json, sys
tmp, out, run, duration, dt = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
rows = [json.loads(line) for line in open(tmp)]
with open(out, "a") as f:
    for r in rows:
        f.write(json.dumps({"run": run, "dt": dt, **r}) + "\n")
end = {(r["code"], r["nu"]): r for r in rows
       if not r.get("summary") and abs(r["t"] - duration) < 1e-6}
cell = lambda r: ("%.5f / %.3f / %+.3f%% / %.2f%%" % (
    r["rms"], r["max"], r["mean_rho_err_pct"], r["max_rho_err_pct"]) if r else "n/a")
print(f"Fixed step {dt:g} s. State at t = {duration:g} s: rms speed (m/s) / max speed (m/s) / "
      "mean(rho/rho_0 - 1) / max(rho/rho_0 - 1)\n")
print("| nu (m^2/s) | mu (Pa s) | SPlisHSPlasH DFSPH | Droplet DFSPH |")
print("|---|---|---|---|")
for nu in sorted({nu for _, nu in end}):
    print(f"| {nu:g} | {1000 * nu:g} | {cell(end.get(('splishsplash', nu)))} "
          f"| {cell(end.get(('droplet', nu)))} |")
split = lambda r: ("%.4f / %.4f" % (r["rms_flow"], r["rms_own"])
                   if r and r.get("rms_flow") is not None else "n/a")
print("\nThe r.m.s. speed split into the flow's (the mean velocity of 8 cm cells) and the "
      "particles' own (about it), m/s:\n")
print("| nu (m^2/s) | SPlisHSPlasH flow / own | Droplet flow / own |")
print("|---|---|---|")
for nu in sorted({nu for _, nu in end}):
    print(f"| {nu:g} | {split(end.get(('splishsplash', nu)))} | {split(end.get(('droplet', nu)))} |")
region = lambda r: (" / ".join("%.4f (%d)" % (r["own_" + k], r["n_" + k])
                               for k in ("top", "wall", "bulk"))
                    if r and "own_top" in r else "n/a")
print("\nThe particles' own motion by region, r.m.s. (particles): the top 4 cm / the rest within "
      "h = 0.04 m of a side wall or the floor / the others, m/s:\n")
print("| nu (m^2/s) | SPlisHSPlasH | Droplet |")
print("|---|---|---|")
for nu in sorted({nu for _, nu in end}):
    print(f"| {nu:g} | {region(end.get(('splishsplash', nu)))} | {region(end.get(('droplet', nu)))} |")
EOF
