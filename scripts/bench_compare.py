#!/usr/bin/env python3
"""Compares `droplet bench` binaries on a noisy machine: interleaved rounds, best and median.

    scripts/bench_compare.py ROUNDS NAME=BINARY [NAME=BINARY ...] [-- BENCH OPTIONS]

Each round runs every binary once with 1 thread and once with 2 (`droplet bench --json
--threads T` plus the options after `--`, e.g. `-- --particles 100000 --steps 20`), so
that slow spells of a shared host hit all of them alike. Prints a Markdown table per
(particles, threads, binary): best and median particle-steps/s, per-stage ns (each the
lowest over the rounds: a stage's time is only ever inflated by a busy host), neighbours and
memory (the table format of docs/performance.md).
"""
import json
import statistics
import subprocess
import sys


def main(argv):
    if len(argv) < 3 or "=" not in argv[2]:
        sys.exit(__doc__)
    rounds = int(argv[1])
    rest = argv[2:]
    extra = rest[rest.index("--") + 1:] if "--" in rest else []
    binaries = dict(b.split("=", 1) for b in (rest[:rest.index("--")] if "--" in rest else rest))
    rows = {}
    for _ in range(rounds):
        for threads in (1, 2):
            for name, binary in binaries.items():
                cmd = [binary, "bench", "--json", "--threads", str(threads), *extra]
                out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
                for case in json.loads(out):
                    rows.setdefault((case["particles"], threads, name), []).append(case)
    print("| particles | threads | build | best p-steps/s | median | per thread (best) | grid+sort ns "
          "| density ns | forces ns | surface ns | solve ns | integration ns | neighbours | heap B/p "
          "| peak RSS B/p |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for (n, threads, name), cases in sorted(rows.items(), key=lambda kv: (kv[0][1], kv[0][0], kv[0][2])):
        best = max(cases, key=lambda c: c["particle_steps_per_second"])
        median = statistics.median(c["particle_steps_per_second"] for c in cases)
        ns = {k: min(c["ns_per_particle"][k] for c in cases) for k in best["ns_per_particle"]}
        rss = best["peak_rss_bytes_per_particle"]
        print(f"| {n:,} | {threads} | {name} | {best['particle_steps_per_second']:.3g} | {median:.3g} "
              f"| {best['particle_steps_per_second_per_thread']:.3g} | {ns['grid_and_sort']:.1f} "
              f"| {ns['density']:.1f} | {ns['forces']:.1f} | {ns['surface_tension']:.1f} "
              f"| {ns['pressure_solve']:.1f} | {ns['integration']:.1f} "
              f"| {best['average_neighbours']:.1f} | {best['heap_bytes_per_particle']:.1f} "
              f"| {rss if rss is None else round(rss)} |")


if __name__ == "__main__":
    main(sys.argv)
