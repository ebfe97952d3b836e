#!/usr/bin/env bash
# The oscillating drop of `droplet validate oscillating_drop` (R = 0.1 m, sigma = 1 N/m,
# Akinci et al. 2013, mu = 0.2 Pa s / nu = 2e-4 m^2/s unless NU is given, zero gravity, mode-2
# flow v = EPS (-x, -y, 2z), EPS = 0.5 1/s unless given) in Droplet and SPlisHSPlasH 2.19, side by side, on the same
# particles and the same Akinci coefficient gamma (Droplet's for sigma = 1 N/m).
#
# Droplet: crates/droplet/examples/zorilla_drop.rs in `ring` mode (adaptive step, at most
# 2 ms); SPlisHSPlasH: peers/splishsplash/oscillating_drop.py (fixed 1 ms step). Both rest
# SETTLE seconds first (default 1, as the validation case), then start the flow.
#
# Prints each code's peak, zero crossings and period; the JSON rows of SPlisHSPlasH go to
# peers/results-oscillating_drop.jsonl (ignored).
#
# Needs: cargo build --release -p droplet --example zorilla_drop, and peers/.venv with
# pysplishsplash 2.19.0.
# EPS (default 0.5 1/s) is the flow's strain rate (0.1: the validation's small swing); NU
# (default 2e-4 m^2/s) the kinematic viscosity of both (Droplet's mu = 1000 NU).
# usage: [SETTLE=S] [DURATION=S] [EPS=E] [NU=N] peers/oscillating_drop.sh [SOLVER] [SPACING]
#        (SOLVER dfsph or wcsph, default dfsph; SPACING default 0.0125)
set -euo pipefail
cd "$(dirname "$0")/.."
SOLVER=${1:-dfsph}
SPACING=${2:-0.0125}
SETTLE=${SETTLE:-1}
DURATION=${DURATION:-3}
EPS=${EPS:-0.5}
NU=${NU:-2e-4}
MU=$(python3 -c "print(1000 * $NU)")
OUT=${OUT:-peers/results-oscillating_drop.jsonl}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
cp target/release/examples/zorilla_drop "$TMP/zorilla_drop"

echo "Droplet ($SOLVER) ..." >&2
SOLVER=$SOLVER SETTLE=$SETTLE EPS=$EPS VISCOSITY=$MU DUMP_POSITIONS="$TMP/positions.txt" \
  "$TMP/zorilla_drop" ring akinci2013 "$SPACING" "$DURATION" >"$TMP/droplet.txt"
GAMMA=$(sed -n 's/.*akinci2013 gamma \([0-9.e+-]*\) for sigma.*/\1/p' "$TMP/droplet.txt")
echo "SPlisHSPlasH ($SOLVER, gamma $GAMMA) ..." >&2
DT=1e-3
[ "$SOLVER" = wcsph ] && DT=2.5e-4
OMP_NUM_THREADS=2 LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 \
  peers/.venv/bin/python peers/splishsplash/oscillating_drop.py --positions "$TMP/positions.txt" \
  --method "$SOLVER" --gamma "$GAMMA" --duration "$DURATION" --settle "$SETTLE" --dt "$DT" \
  --eps "$EPS" --nu "$NU" \
  2>/dev/null | tee -a "$OUT" >"$TMP/sph.jsonl"

echo "Droplet $SOLVER: $(grep '^peak' "$TMP/droplet.txt"); $(grep '^extrema' "$TMP/droplet.txt")"
python3 - "$TMP/sph.jsonl" "$SOLVER" <<'EOF'
import json, sys
rows = [json.loads(line) for line in open(sys.argv[1])]
s = [r for r in rows if r.get("summary")][-1]
period = "none" if s["period"] is None else "%.3f s (%+.1f %%)" % (
    s["period"], 100 * (s["period"] / s["rayleigh_period"] - 1))
ext = "none" if s["extrema_period"] is None else "%.3f s (%+.1f %%)" % (
    s["extrema_period"], 100 * (s["extrema_period"] / s["rayleigh_period"] - 1))
print("SPlisHSPlasH %s: peak %.3e m^2 at %.2f s; zero crossings [%s] s (all: [%s]); period %s "
      "(Rayleigh %.3f s); extrema [%s] s, period from them %s; %d steps, %.1f s wall" % (
          sys.argv[2], s["peak"]["deformation"], s["peak"]["t"],
          ", ".join("%.3f" % c for c in s["zero_crossings"]),
          ", ".join("%.3f" % c for c in s["all_zero_crossings"]), period,
          s["rayleigh_period"], ", ".join("%.2f" % c for c in s["extrema"]), ext,
          s["steps"], s["wall_seconds"]))
EOF
