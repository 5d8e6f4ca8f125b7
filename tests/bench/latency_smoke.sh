#!/usr/bin/env bash
# bench_latency_smoke: tensorhap-bench latency runs end to end (1 s per run, 1 and 4 kHz, idle and under stress-ng)
# and writes well-formed outputs. Timings are never asserted: only that every run produced its rows, histograms and
# plots. Usage: latency_smoke.sh BUILD_DIR OUT_DIR
set -euo pipefail
build=$1 out=$2
cd "$(dirname "$0")/../.."
rm -rf "$out"
/usr/bin/python3 tests/bench/latency.py --build-dir "$build" --out "$out" --seconds 1 --rates 1000,4000 \
  --loads idle,stress
fail() { echo "bench_latency_smoke: FAIL: $*" >&2; exit 1; }
for f in latency.csv latency.json latency.md histogram.csv latency_1000.png latency_4000.png stages.png; do
  [ -s "$out/$f" ] || fail "$out/$f is missing or empty"
done
for rate in 1000.0 4000.0; do
  for load in idle stress; do
    n=$(grep -c "^$rate,$load,tensorhapd," "$out/latency.csv" || true)
    [ "$n" -eq 8 ] || fail "latency.csv: $n tensorhapd rows for $rate Hz $load (expected 8: 2 wake-up + 6 stages)"
    if [ "$(id -u)" -eq 0 ]; then
      grep -q "^$rate,$load,cyclictest,wake_latency," "$out/latency.csv" || fail "latency.csv: no cyclictest row for $rate Hz $load"
    fi
  done
done
# Every tensorhapd wake-up histogram holds exactly the run's ticks.
/usr/bin/python3 - "$out" <<'PY'
import csv, json, sys
out = sys.argv[1]
runs = json.load(open(f"{out}/latency.json"))["runs"]
hist = {}
for r in csv.DictReader(open(f"{out}/histogram.csv")):
    if r["source"] == "tensorhapd":
        k = (float(r["rate_hz"]), r["load"])
        hist[k] = hist.get(k, 0) + int(r["count"])
for r in runs:
    k = (float(r["rate_hz"]), r["load"])
    if hist.get(k) != r["summary"]["ticks"]:
        sys.exit(f"bench_latency_smoke: FAIL: histogram for {k} holds {hist.get(k)} ticks, the run had {r['summary']['ticks']}")
print("bench_latency_smoke: ok:", ", ".join(f"{r['rate_hz']:g} Hz {r['load']}: {r['summary']['ticks']} ticks" for r in runs))
PY
