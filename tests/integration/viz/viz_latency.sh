#!/usr/bin/env bash
# Measures end-to-end latency, draw_t.utime -> the browser frame that shows it, in a private network namespace
# (unshare -n, udpm on its own loopback), with headless Chromium on the page (viz_latency.mjs prints the stages).
# The publisher is either
#   mklog  (default): tensorhap-viz-mklog --publish, stamping each draw_t with the wall clock as it publishes it;
#   bridge:           the real chain, tensorhapd on the simulated rig -> shm -> tensorhap-bridge -> udpm.
# Not a ctest: a measurement (about 15 s; bridge mode builds the liver's bank first).
#   tests/integration/viz/viz_latency.sh BUILD_DIR [SECONDS] [mklog|bridge]      e.g. viz_latency.sh build 8 bridge
set -euo pipefail
build=$(cd "$1" && pwd)
seconds=${2:-8}
mode=${3:-mklog}
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../../.." && pwd)
if [[ -z ${TENSORHAP_IN_NETNS:-} ]]; then
  exec unshare -n env TENSORHAP_IN_NETNS=1 "$0" "$@"
fi
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
url="udpm://239.255.76.67:7667?ttl=0"
port=18080
out=$build/test-artifacts/viz_latency
mkdir -p "$out"
pids=()
trap 'for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done' EXIT
"$build/viz/tensorhap-viz" --lcm-url "$url" --port "$port" 2>"$out/gateway.err" &
pids+=($!)
run_s=$((seconds + 6))
if [[ $mode == bridge ]]; then
  "$build/offline/tensorhap-build" build "$src/config/scenes/liver.toml" -o "$out/liver.bank" >/dev/null 2>&1
  sed "s|^name = \"/tensorhap.telemetry\"|name = \"/tensorhap-viz-latency-$$\"|" "$src/config/rigs/sim.toml" \
    >"$out/sim.toml"
  common=(--config "$out/sim.toml" --scene "$src/config/scenes/liver.toml" --bank "$out/liver.bank")
  "$build/apps/tensorhap-bridge" "${common[@]}" --lcm-url "$url" --rate 60 --duration $((run_s + 1)) \
    >"$out/bridge.txt" 2>&1 &
  pids+=($!)
  sleep 0.5
  "$build/apps/tensorhapd" "${common[@]}" --realtime ignore --duration "$run_s" --out "$out/run" \
    >"$out/daemon.txt" 2>&1 &
  pids+=($!)
else
  "$build/tests/integration/viz/tensorhap-viz-mklog" --publish "$url" --duration "$run_s" >/dev/null &
  pids+=($!)
fi
for _ in $(seq 50); do curl -sf "http://127.0.0.1:$port/" -o /dev/null && break; sleep 0.1; done
echo "publisher: $mode"
node "$here/viz_latency.mjs" --url "http://127.0.0.1:$port/" --node-modules "$build/viz/npm/node_modules" \
  --seconds "$seconds" --out "$out/latency-$mode.json"
