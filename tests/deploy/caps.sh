#!/usr/bin/env bash
# Are the capabilities and limits tensorhapd.service grants enough for the loop's real-time set-up, and needed?
# Runs the real tensorhapd (simulated rig, 1 s, [realtime] policy = "enforce") as an unprivileged user with exactly
# the unit's AmbientCapabilities/CapabilityBoundingSet (CAP_SYS_NICE CAP_IPC_LOCK), LimitRTPRIO=90,
# LimitMEMLOCK=infinity and NoNewPrivileges (setpriv + prlimit, as systemd would set them): it must get SCHED_FIFO
# and locked memory. Then without CAP_SYS_NICE, and without CAP_IPC_LOCK under a 64 kB memlock limit: enforce
# must refuse, naming what it could not get. /dev/cpu_dma_latency is root-only here (the package's udev rule gives
# it to group tensorhap on a rig PC), so dma_latency is off in this test's config.
#   caps.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1 src=$2
[ "$(id -u)" = 0 ] || { echo "SKIP: needs root to drop to another user"; exit 77; }
command -v setpriv >/dev/null && command -v prlimit >/dev/null || { echo "SKIP: no setpriv/prlimit"; exit 77; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
chmod 755 "$tmp"
# Everything nobody needs, in a directory nobody can reach: the source and build trees may sit under a private
# directory (a CI clone in a mktemp -d is 0700).
mkdir -p "$tmp/scenes" "$tmp/meshes"
cp "$src/config/scenes/liver.toml" "$tmp/scenes/"
cp "$src/config/meshes/liver.msh" "$tmp/meshes/"
install -m 755 "$build/apps/tensorhapd" "$tmp/tensorhapd"
"$build/offline/tensorhap-build" build "$tmp/scenes/liver.toml" -o "$tmp/liver.bank" > /dev/null 2>&1
chmod -R a+rX "$tmp"
sed -e 's/^policy = "ignore"/policy = "enforce"/' -e 's/^dma_latency = true/dma_latency = false/' \
    -e "s|^name = \"/tensorhap.telemetry\"|name = \"/tensorhap.caps-test.$$\"|" "$src/config/rigs/sim.toml" > "$tmp/rig.toml"
grep -q '^policy = "enforce"' "$tmp/rig.toml" && grep -q '^dma_latency = false' "$tmp/rig.toml" || {
  echo "FAIL: could not derive the test config from sim.toml"; exit 1; }
mkdir -m 777 "$tmp/out"
# The unit's limits where this machine lets root raise them (CAP_SYS_RESOURCE); otherwise the inherited ones, which
# only makes the positive case harder (the capabilities then carry it alone).
if prlimit --rtprio=90:90 --memlock=unlimited:unlimited true 2>/dev/null; then
  limits="--rtprio=90:90 --memlock=unlimited:unlimited"
else
  limits=""
  echo "note: cannot raise RLIMIT_RTPRIO/MEMLOCK here (no CAP_SYS_RESOURCE): inherited rtprio $(ulimit -Hr), memlock $(ulimit -Hl) kB"
fi
# run NAME CAPS [PRLIMIT ARGS]: tensorhapd as nobody with exactly CAPS (comma list of +cap), under the unit's
# limits or, for the refusals, under lowered ones (so that a limit does not stand in for the missing capability).
run() {
  local name=$1 caps=$2 lim=${3:-$limits}
  # shellcheck disable=SC2086
  prlimit $lim \
    setpriv --reuid=65534 --regid=65534 --clear-groups --no-new-privs \
      --inh-caps="-all$caps" --ambient-caps="-all$caps" --bounding-set="-all$caps" \
      "$tmp/tensorhapd" --config "$tmp/rig.toml" --scene "$tmp/scenes/liver.toml" --bank "$tmp/liver.bank" \
      --duration 1 --out "$tmp/out/$name" > "$tmp/$name.log" 2>&1
}
fail=0
if run unit ",+sys_nice,+ipc_lock" && grep -q "running: SCHED_FIFO 80, .*memory locked" "$tmp/unit.log"; then
  echo "with CAP_SYS_NICE CAP_IPC_LOCK as nobody: $(grep 'running:' "$tmp/unit.log")"
else
  cat "$tmp/unit.log"; echo "FAIL: the unit's capabilities are not enough for the real-time set-up"; fail=1
fi
# refused NAME CAPS LIMITS PATTERN WHAT: enforce must refuse to start, and for the missing capability (PATTERN in
# its message), not for anything else (an unreadable file refuses too).
refused() {
  local name=$1 caps=$2 lim=$3 pattern=$4 what=$5
  if run "$name" "$caps" "$lim"; then
    cat "$tmp/$name.log"; echo "FAIL: enforce ran $what"; fail=1
  elif ! grep -q "real-time setup refused.*$pattern" "$tmp/$name.log"; then
    cat "$tmp/$name.log"; echo "FAIL: $what it stopped, but not for $pattern"; fail=1
  else
    echo "$what: refused: $(grep -m1 'real-time setup refused' "$tmp/$name.log")"
  fi
}
refused nonice ",+ipc_lock" "--rtprio=0:0" "SCHED_FIFO.*CAP_SYS_NICE" "without CAP_SYS_NICE"
refused nolock ",+sys_nice" "--memlock=65536:65536" "mlockall.*CAP_IPC_LOCK" "without CAP_IPC_LOCK (memlock 64 kB)"
[ "$fail" = 0 ] && echo "deploy caps: all checks passed"
exit "$fail"
