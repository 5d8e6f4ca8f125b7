#!/usr/bin/env bash
# The whole chain in one test, live: tensorhapd on the simulated rig with the bundled liver (the demo session) ->
# shared memory -> tensorhap-bridge -> LCM udpm -> tensorhap-viz -> headless Chromium, with lcm-logger recording the
# same LCM traffic. viz_e2e_test.mjs then checks the page against that recording (docs/viz.md, "End to end").
# udpm runs on the loopback of a private network namespace this script makes (unshare -n): never the host's network.
#   viz_e2e_test.sh BUILD_DIR SOURCE_DIR            exit 77 (skipped) only when no namespace can be made
set -euo pipefail
build=$(cd "$1" && pwd) src=$(cd "$2" && pwd)
here=$src/tests/integration/viz
if [[ -z ${TENSORHAP_IN_NETNS:-} ]]; then
  unshare -n true 2>/dev/null || { echo "SKIPPED: cannot create a network namespace (unshare -n)"; exit 77; }
  exec unshare -n env TENSORHAP_IN_NETNS=1 "$0" "$@"
fi
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
url="udpm://239.255.76.67:7667?ttl=0"
port=18090
out=$build/test-artifacts/viz_e2e
rm -rf "$out"
mkdir -p "$out"
pids=()
trap 'for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true' EXIT

"$build/offline/tensorhap-build" build "$src/config/scenes/liver.toml" -o "$out/liver.bank" > "$out/build.txt" 2>&1
sed "s|^name = \"/tensorhap.telemetry\"|name = \"/tensorhap-viz-e2e-$$\"|" "$src/config/rigs/sim.toml" > "$out/sim.toml"
grep -q "tensorhap-viz-e2e-$$" "$out/sim.toml" || { echo "FAILED: could not set the telemetry name"; exit 1; }
common=(--config "$out/sim.toml" --scene "$src/config/scenes/liver.toml" --bank "$out/liver.bank")
seconds=9  # the demo script presses from 1.5 s, holds from 3 s to 5 s, then slides

lcm-logger --lcm-url="$url" -f "$out/session.lcm" > "$out/logger.txt" 2>&1 &
pids+=($!)
"$build/viz/tensorhap-viz" --lcm-url "$url" --port "$port" 2> "$out/gateway.err" &
viz_pid=$!
pids+=($viz_pid)
"$build/apps/tensorhap-bridge" "${common[@]}" --lcm-url "$url" --rate 60 --duration $((seconds + 4)) \
  > "$out/bridge.txt" 2>&1 &
pids+=($!)
for _ in $(seq 50); do curl -sf "http://127.0.0.1:$port/" -o /dev/null && break; sleep 0.1; done
# The browser first (it waits for the session), then the daemon.
node "$here/viz_e2e_test.mjs" --url "http://127.0.0.1:$port/" --node-modules "$build/viz/npm/node_modules" \
  --log "$out/session.lcm" --out "$out" --daemon-out "$out/run" &
browser_pid=$!
sleep 2
"$build/apps/tensorhapd" "${common[@]}" --realtime ignore --duration "$seconds" --out "$out/run" \
  > "$out/daemon.txt" 2>&1 || { echo "FAILED: tensorhapd exit $?"; cat "$out/daemon.txt"; exit 1; }
status=0
wait $browser_pid || status=$?
echo "--- tensorhapd"; sed -n '/summary/,$p' "$out/daemon.txt"
echo "--- tensorhap-bridge"; tail -n 3 "$out/bridge.txt"
kill -TERM $viz_pid 2>/dev/null || true
echo "artefacts: $out (session.lcm: the recording; e2e.png: the page mid-press)"
exit $status
