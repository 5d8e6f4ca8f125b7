#!/usr/bin/env bash
# The systemd units as they are installed: cmake/DeployInstall.cmake into a scratch prefix (the same code path as
# `cmake --install`), with the executables the units name linked to the build tree. Then, for every unit:
#   systemd-analyze verify: exit 0 and no warning at all (it exits 0 on an unknown key, so stderr must be empty);
#   systemd-analyze security --offline=true: tensorhapd <= $TENSORHAPD_EXPOSURE (the figure in docs/operations.md),
#   tensorhap-bridge and tensorhap-viz <= $OTHER_EXPOSURE;
# and the settings the design requires (Type=notify, watchdog, capabilities, no RestrictRealtime/PrivateNetwork...).
# Finally a misspelt key must make the verify check fail (the check can fail).
#   units.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1 src=$2
command -v systemd-analyze >/dev/null || { echo "SKIP: no systemd-analyze"; exit 77; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
p=$tmp/prefix
mkdir -p "$p/bin"
ln -s "$build/apps/tensorhapd" "$p/bin/tensorhapd"
ln -s "$build/apps/tensorhap-bridge" "$p/bin/tensorhap-bridge"
ln -s "$build/offline/tensorhap-build" "$p/bin/tensorhap-build"
ln -s "$build/viz/tensorhap-viz" "$p/bin/tensorhap-viz"
cmake -DCMAKE_INSTALL_PREFIX="$p" -DTH_SRC="$src" -DTH_WORK="$tmp/work" -DTH_UNITDIR=lib/systemd/system \
  -DTH_SYSTEMD_LIBDIR=lib -DTH_BINDIR_REL=bin -DTH_DATADIR_REL=share -DTH_DOCDIR_REL=share/doc/tensorhap \
  -P "$src/cmake/DeployInstall.cmake" > "$tmp/install.log"
u=$p/lib/systemd/system
units=(tensorhapd.service tensorhap-bank.service tensorhap-bridge.service tensorhap-viz.service tensorhap.target)
cp "$u/tensorhap-can@.service" "$tmp/tensorhap-can@can0.service"
fail=0
verify() {  # verify FILE...: no output at all
  local out
  out=$(cd "$(dirname "$1")" && systemd-analyze verify "$@" 2>&1) || { echo "$out"; return 1; }
  [ -z "$out" ] || { echo "$out"; return 1; }
}
for f in "${units[@]}"; do
  if verify "$u/$f"; then echo "verify $f: clean"; else echo "FAIL: systemd-analyze verify $f"; fail=1; fi
done
if verify "$tmp/tensorhap-can@can0.service"; then echo "verify tensorhap-can@can0.service: clean"; else
  echo "FAIL: systemd-analyze verify tensorhap-can@can0.service"; fail=1; fi

exposure() { systemd-analyze security --offline=true "$1" 2>&1 | sed -n 's/.*Overall exposure level for .*: \([0-9.]*\) .*/\1/p'; }
le() { awk -v a="$1" -v b="$2" 'BEGIN { exit !(a <= b + 1e-9) }'; }
for f in tensorhapd.service tensorhap-bridge.service tensorhap-viz.service tensorhap-bank.service; do
  e=$(exposure "$u/$f")
  [ -n "$e" ] || { echo "FAIL: no exposure figure for $f"; fail=1; continue; }
  limit=$OTHER_EXPOSURE
  [ "$f" = tensorhapd.service ] && limit=$TENSORHAPD_EXPOSURE
  if le "$e" "$limit"; then echo "exposure $f: $e (limit $limit)"; else echo "FAIL: exposure $f: $e > $limit"; fail=1; fi
done

# The settings the design asks for, in tensorhapd.service.
d=$u/tensorhapd.service
need() { grep -qx -- "$1" "$d" || { echo "FAIL: tensorhapd.service lacks '$1'"; fail=1; }; }
need "Type=notify"
need "WatchdogSec=2s"
need "Restart=on-failure"
need "User=tensorhap"
need "AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK"
need "CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK"
need "LimitRTPRIO=90"
need "LimitMEMLOCK=infinity"
need "ProtectSystem=strict"
need "ProtectHome=yes"
need "PrivateTmp=yes"
need "NoNewPrivileges=yes"
need "RestrictAddressFamilies=AF_CAN AF_UNIX AF_NETLINK"
need "SystemCallArchitectures=native"
need "DeviceAllow=/dev/cpu_dma_latency rw"
for k in RestrictRealtime PrivateNetwork PrivateUsers DynamicUser; do
  ! grep -q "^$k=" "$d" || { echo "FAIL: tensorhapd.service sets $k= (the loop needs SCHED_FIFO, can0, real caps)"; fail=1; }
done
grep -q "^ExecStart=$p/bin/tensorhapd .*--duration 0" "$d" || { echo "FAIL: ExecStart"; fail=1; }
grep -q "^EnvironmentFile=$p/etc/tensorhap/tensorhap.env$" "$d" || { echo "FAIL: EnvironmentFile"; fail=1; }
# The bridge must see the daemon's /dev/shm: neither unit may replace /dev/shm (TemporaryFileSystem, InaccessiblePaths).
for f in tensorhapd.service tensorhap-bridge.service; do
  ! grep -Eq '^(TemporaryFileSystem|InaccessiblePaths|TemporaryFileSystem)=.*/dev' "$u/$f" || {
    echo "FAIL: $f hides /dev/shm"; fail=1; }
done
grep -qx "RestrictAddressFamilies=AF_INET AF_UNIX" "$u/tensorhap-bridge.service" || { echo "FAIL: bridge families"; fail=1; }
grep -qx "RestrictAddressFamilies=AF_INET AF_INET6 AF_UNIX" "$u/tensorhap-viz.service" || { echo "FAIL: viz families"; fail=1; }
for f in tensorhapd.service tensorhap-bridge.service tensorhap-viz.service; do
  grep -qx "WantedBy=tensorhap.target" "$u/$f" || { echo "FAIL: $f not in tensorhap.target"; fail=1; }
done
grep -q "^Wants=tensorhapd.service tensorhap-bridge.service tensorhap-viz.service$" "$u/tensorhap.target" || {
  echo "FAIL: target"; fail=1; }
# Installed next to the units: config, tmpfiles, sysusers, udev rule, networkd example.
for f in etc/tensorhap/rig.toml etc/tensorhap/tensorhap.env lib/tmpfiles.d/tensorhap.conf lib/sysusers.d/tensorhap.conf \
         lib/udev/rules.d/60-tensorhap.rules share/tensorhap/systemd/80-tensorhap-can0.network; do
  [ -s "$p/$f" ] || { echo "FAIL: $f not installed"; fail=1; }
done
# The env file names files that exist in this prefix layout, except the bank (built by tensorhap-bank.service).
grep -q "^TENSORHAP_RIG=$p/etc/tensorhap/rig.toml$" "$p/etc/tensorhap/tensorhap.env" || { echo "FAIL: env RIG"; fail=1; }
grep -q "^TENSORHAP_BANK=$p/var/lib/tensorhap/banks/liver.bank$" "$p/etc/tensorhap/tensorhap.env" || { echo "FAIL: env BANK"; fail=1; }

# tensorhap-bank.service's command as systemd would run it ($$ is a literal $), with the env file's variables:
# the first run builds the missing bank, the second finds it current and leaves it alone.
mkdir -p "$p/share/tensorhap" "$p/var/lib/tensorhap/banks"
ln -s "$src/config" "$p/share/tensorhap/config"
cmd=$(sed -n 's/^ExecStart=//p' "$u/tensorhap-bank.service" | sed 's/\$\$/$/g')
runbank() { (set -a; . "$p/etc/tensorhap/tensorhap.env"; set +a; eval "$cmd") > "$tmp/bank.log" 2>&1; }
bankf=$p/var/lib/tensorhap/banks/liver.bank
if runbank && [ -s "$bankf" ]; then
  m1=$(stat -c %Y.%i "$bankf")
  sleep 1
  if runbank && [ "$(stat -c %Y.%i "$bankf")" = "$m1" ]; then echo "tensorhap-bank.service: builds, then keeps a current bank"
  else cat "$tmp/bank.log"; echo "FAIL: tensorhap-bank.service rebuilt a current bank"; fail=1; fi
else
  cat "$tmp/bank.log"; echo "FAIL: tensorhap-bank.service did not build the bank"; fail=1
fi

# The check itself can fail: a misspelt key and a missing executable.
sed 's/^NoNewPrivileges=yes/NoNewPrivilegs=yes/' "$d" > "$u/broken.service"
if verify "$u/broken.service" > /dev/null; then echo "FAIL: verify accepted a misspelt key"; fail=1; fi
sed "s|$p/bin/tensorhapd|$p/bin/missing|" "$d" > "$u/broken.service"
if verify "$u/broken.service" > /dev/null; then echo "FAIL: verify accepted a missing executable"; fail=1; fi
sed '/^ProtectSystem=/d; /^ProtectHome=/d' "$d" > "$u/broken.service"
e=$(exposure "$u/broken.service")
if le "$e" "$TENSORHAPD_EXPOSURE"; then echo "FAIL: exposure check blind ($e without ProtectSystem/ProtectHome)"; fail=1; fi
rm -f "$u/broken.service"
[ "$fail" = 0 ] && echo "deploy units: all checks passed"
exit "$fail"
