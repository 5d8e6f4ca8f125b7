#!/usr/bin/env bash
# tensorhapd end to end as a process: builds the bundled liver's bank, runs 1.5 s of the default session on the
# simulated rig and checks the summary and the trace; then checks that a stale bank is refused with a clear line.
#   tensorhapd_smoke.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1 src=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$build/offline/tensorhap-build" build "$src/config/scenes/liver.toml" -o "$tmp/liver.bank" >/dev/null
# The bundled rig with a telemetry segment of its own, so that another tensorhapd test (ctest -j) cannot collide.
sed "s|^name = \"/tensorhap.telemetry\"|name = \"/tensorhap.smoke.$$\"|" "$src/config/rigs/sim.toml" > "$tmp/rig.toml"
grep -q "^name = \"/tensorhap.smoke.$$\"" "$tmp/rig.toml" || { echo "FAIL: no telemetry name to replace in sim.toml"; exit 1; }
"$build/apps/tensorhapd" --config "$tmp/rig.toml" --scene "$src/config/scenes/liver.toml" \
  --bank "$tmp/liver.bank" --duration 1.5 --out "$tmp/session" --realtime ignore > "$tmp/out.txt"
cat "$tmp/out.txt"
grep -q '"faults": "none"' "$tmp/session/summary.json" || { echo "FAIL: faults in summary"; exit 1; }
ticks=$(sed -n 's/.*"ticks": \([0-9]*\).*/\1/p' "$tmp/session/summary.json")
[ "$ticks" -ge 1300 ] || { echo "FAIL: $ticks ticks in 1.5 s at 1 kHz"; exit 1; }
rows=$(($(wc -l < "$tmp/session/trace.csv") - 1))
[ "$rows" -ge 1300 ] || { echo "FAIL: trace has $rows rows"; exit 1; }
head -1 "$tmp/session/trace.csv" | grep -q '^tick,t_s,.*,wake_jitter_us,overruns,skipped_deadlines$' \
  || { echo "FAIL: trace header"; exit 1; }
# --no-trace: the summary, no trace.
"$build/apps/tensorhapd" --config "$tmp/rig.toml" --scene "$src/config/scenes/liver.toml" \
  --bank "$tmp/liver.bank" --duration 0.3 --out "$tmp/quiet" --realtime ignore --no-trace > "$tmp/quiet.txt"
grep -q '"trace_rows": 0' "$tmp/quiet/summary.json" || { echo "FAIL: --no-trace summary"; exit 1; }
[ ! -e "$tmp/quiet/trace.csv" ] && [ ! -e "$tmp/quiet/trace.csv.tmp" ] || { echo "FAIL: --no-trace wrote a trace"; exit 1; }
grep -q "trace: off (--no-trace)" "$tmp/quiet.txt" || { echo "FAIL: --no-trace not in the summary"; exit 1; }
# A scene edited after the bank was built: refused, naming the bank and saying how to fix it.
cp "$src/config/scenes/liver.toml" "$tmp/liver.toml"
sed -i 's|"../meshes/liver.msh"|"'"$src"'/config/meshes/liver.msh"|' "$tmp/liver.toml"
echo "# edited" >> "$tmp/liver.toml"
if "$build/apps/tensorhapd" --config "$src/config/rigs/sim.toml" --scene "$tmp/liver.toml" --bank "$tmp/liver.bank" \
     --check-config 2> "$tmp/err.txt"; then
  echo "FAIL: a stale bank was accepted"; exit 1
fi
grep -q "liver.bank: stale: .*rebuild it with tensorhap-build build" "$tmp/err.txt" || { cat "$tmp/err.txt"; exit 1; }
echo "tensorhapd smoke: $ticks ticks, $rows trace rows, --no-trace writes none, stale bank refused"
