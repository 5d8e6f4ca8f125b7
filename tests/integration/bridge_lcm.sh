#!/usr/bin/env bash
# tensorhap-bridge end to end over real UDP multicast, inside a private network namespace this test makes itself
# (never on the host's interfaces; ../shared/FACTS.md): tensorhapd (sim rig) + tensorhap-bridge (udpm://) +
# lcm-logger recording, with a daemon restart in the middle; bridge_log_check then decodes the log (four channels,
# every message < 64 kB, patches belong to announced loads, two generations). Then the "never slows the daemon"
# check on counts: the same 2 s session alone and with the bridge flat out (--rate 0): the daemon's trace reader
# misses no tick, and overruns do not grow beyond a noise allowance of 2 (timing itself: scripts/bench-bridge).
#   bridge_lcm.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1 src=$2
if [ "${TENSORHAP_IN_NETNS:-}" != 1 ]; then
  if ! unshare -n true 2>/dev/null; then
    echo "SKIP: cannot create a network namespace (needs root or user namespaces)"; exit 77
  fi
  exec env TENSORHAP_IN_NETNS=1 unshare -n "$0" "$@"
fi
ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
url="udpm://239.255.76.67:7667?ttl=0"

tmp=$(mktemp -d)
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; rm -rf "$tmp"; }
trap cleanup EXIT
"$build/offline/tensorhap-build" build "$src/config/scenes/liver.toml" -o "$tmp/liver.bank" >/dev/null
# A private telemetry name: other sessions on this machine (a demo, another test) are not disturbed.
sed "s|^name = \"/tensorhap.telemetry\"|name = \"/tensorhap-bridge-test-$$\"|" "$src/config/rigs/sim.toml" \
  > "$tmp/sim.toml"
grep -q "tensorhap-bridge-test-$$" "$tmp/sim.toml" || { echo "FAIL: sim.toml has no telemetry name to replace"; exit 1; }
daemon=("$build/apps/tensorhapd" --config "$tmp/sim.toml" --scene "$src/config/scenes/liver.toml"
        --bank "$tmp/liver.bank" --realtime ignore)
bridge=("$build/apps/tensorhap-bridge" --config "$tmp/sim.toml" --scene "$src/config/scenes/liver.toml"
        --bank "$tmp/liver.bank" --lcm-url "$url")

# ---- 1. A recorded session with a daemon restart.
lcm-logger --lcm-url="$url" -q -f "$tmp/session.lcm" & pids+=($!); logger=$!
"${bridge[@]}" --rate 60 --duration 6 --stats-json "$tmp/bridge.json" > "$tmp/bridge.txt" & pids+=($!); bp=$!
sleep 0.3
"${daemon[@]}" --duration 2 --out "$tmp/run1" > /dev/null
sleep 0.5
"${daemon[@]}" --duration 2 --out "$tmp/run2" > /dev/null
wait "$bp"
sleep 0.2
kill -INT "$logger"; wait "$logger" || true
cat "$tmp/bridge.txt"
grep -q "attaches 2" "$tmp/bridge.txt" || { echo "FAIL: the bridge did not re-attach to the restarted daemon"; exit 1; }
"$build/tests/unit/bridge/bridge_log_check" "$tmp/session.lcm" --min-draws 150 | tee "$tmp/check.txt"
grep -q "generations 2," "$tmp/check.txt" || { echo "FAIL: expected two daemon generations in the log"; exit 1; }
# lcm-logplayer replays the log (to a second namespace-local address that nothing reads): it accepts the file.
lcm-logplayer --lcm-url="udpm://239.255.76.68:7668?ttl=0" -s 20 "$tmp/session.lcm" > /dev/null 2>&1 ||
  { echo "FAIL: lcm-logplayer could not replay the log"; exit 1; }
# The Java types lcm-spy uses decode the same log (when ctest's lcm_java_types_build has made the jar).
jar="$build/msg/tensorhap_lcm_types.jar"
if [ -f "$jar" ] && [ -f /usr/share/java/lcm.jar ] && command -v java >/dev/null; then
  java -cp "/usr/share/java/lcm.jar:$jar" "$src/tests/integration/LogDecode.java" "$tmp/session.lcm"
  # lcm-spy finds types by scanning the class path with ClassDiscoverer: it must list all five.
  n=$(java -cp "/usr/share/java/lcm.jar:$jar" lcm.util.ClassDiscoverer 2>/dev/null | grep -c ' class tensorhap\.' || true)
  [ "$n" = 5 ] || { echo "FAIL: lcm-spy's ClassDiscoverer finds $n tensorhap types in $jar, not 5"; exit 1; }
  echo "java types: lcm-spy's ClassDiscoverer finds the 5 tensorhap types"
else
  echo "java types: not checked (no $jar, /usr/share/java/lcm.jar or java)"
fi

# ---- 2. Counts with and without the bridge flat out.
summary_field() { sed -n "s/.*\"$2\": \([0-9]*\).*/\1/p" "$1" | head -1; }
"${daemon[@]}" --duration 2 --out "$tmp/alone" > "$tmp/alone.txt"
"${bridge[@]}" --rate 0 --duration 4 --stats-json "$tmp/flat.json" > "$tmp/flat.txt" & pids+=($!); bp=$!
sleep 0.3
"${daemon[@]}" --duration 2 --out "$tmp/with" > "$tmp/with.txt"
wait "$bp"
o0=$(summary_field "$tmp/alone/summary.json" overruns) o1=$(summary_field "$tmp/with/summary.json" overruns)
m1=$(sed -n 's/.*rows, \([0-9]*\) missed.*/\1/p' "$tmp/with.txt")
draws=$(sed -n 's/.*"TENSORHAP_DRAW": {"messages": \([0-9]*\).*/\1/p' "$tmp/flat.json")
echo "flat out: bridge sent $draws draws; daemon overruns alone $o0, with the bridge $o1; trace missed $m1"
[ "$m1" = 0 ] || { echo "FAIL: the daemon's own reader missed $m1 ticks with the bridge running"; exit 1; }
[ "$o1" -le $((o0 + 2)) ] || { echo "FAIL: overruns $o0 -> $o1 with the bridge flat out"; exit 1; }
[ "$draws" -ge 1000 ] || { echo "FAIL: flat out sent only $draws draws"; exit 1; }
echo "bridge_lcm: ok"
