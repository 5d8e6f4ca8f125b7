#!/usr/bin/env bash
# tensorhap-viz live on udpm, inside a private network namespace this script makes (unshare -n: nothing reaches the
# host's interfaces; multicast is routed on the namespace's own loopback). Two publishers:
#   1. lcm-logplayer (the real LCM peer) plays tensorhap-viz-mklog's log: a WebSocket client checks that the load,
#      all patches and the draws come through, every draw's f_out_N equal to the log's;
#   2. tensorhap-viz-mklog --publish: live draws stamped with the wall clock, for publisher -> gateway -> client
#      latency (printed).
#   viz_udpm_test.sh VIZ MKLOG WORKDIR         (exit 77: skipped, no unshare -n here)
set -uo pipefail
viz=$1 mklog=$2 work=$3
here=$(cd "$(dirname "$0")" && pwd)
if [[ -z ${TENSORHAP_IN_NETNS:-} ]]; then
  if ! unshare -n true 2>/dev/null; then
    echo "SKIP: cannot unshare a network namespace (needs root or user namespaces)"
    exit 77
  fi
  exec unshare -n env TENSORHAP_IN_NETNS=1 "$0" "$@"
fi
set -e
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
mkdir -p "$work"
url="udpm://239.255.76.67:7667?ttl=0"
port=18080  # a namespace of our own: no one else listens here

"$mklog" --out "$work/viz.lcm" --duration 6 >/dev/null
"$viz" --lcm-url "$url" --port "$port" 2>"$work/viz.err" &
vizpid=$!
trap 'kill $vizpid 2>/dev/null || true' EXIT
for _ in $(seq 50); do curl -sf "http://127.0.0.1:$port/" -o /dev/null && break; sleep 0.1; done

rc=0
echo "== lcm-logplayer -> tensorhap-viz (udpm) -> WebSocket client"
node --no-warnings --experimental-websocket "$here/viz_ws_probe.mjs" --port "$port" --seconds 5 \
  --expect-log "$work/viz.lcm" &
probe=$!
sleep 0.5
lcm-logplayer --lcm-url="$url" --speed 2 "$work/viz.lcm" >/dev/null
wait $probe || rc=1

echo "== tensorhap-viz-mklog --publish (live, wall-clock utime) -> tensorhap-viz (udpm) -> WebSocket client"
node --no-warnings --experimental-websocket "$here/viz_ws_probe.mjs" --port "$port" --seconds 4 --live \
  --out "$work/live-latency.json" &
probe=$!
sleep 0.5
"$mklog" --publish "$url" --duration 3 >/dev/null
wait $probe || rc=1

kill -TERM $vizpid
wait $vizpid || { echo "FAIL tensorhap-viz exit $?"; rc=1; }
trap - EXIT
tail -1 "$work/viz.err"
grep -q " 0 undecodable" "$work/viz.err" || { echo "FAIL undecodable messages"; rc=1; }
[[ $rc -eq 0 ]] && echo "viz_udpm_test: all passed"
exit $rc
