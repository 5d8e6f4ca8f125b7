#!/usr/bin/env bash
# tensorhap-rigsim on a real SocketCAN bus (vcan0 inside user-mode Linux, via tests/hil/uml_run.sh): cansend pokes
# it as a master would, candump records the bus, and the guest checks the frames: three boot-ups, an expedited SDO
# upload of 0x1000, heartbeats per 0x1017, TPDOs on SYNC once operational, the CiA 402 walk by RPDO, a scripted
# EMCY, a bus-off error frame (CAN_ERR_FLAG), and a `die` fault ending in SIGKILL (exit 137). The simulator runs
# 12 s: system calls and process starts are slow in the guest, so cansend needs a few hundred ms per frame.
#   uml_smoke.sh <tensorhap-rigsim> <source dir>          (host side: boots the guest)
#   uml_smoke.sh --guest <tensorhap-rigsim> <source dir>  (inside the guest)
set -uo pipefail
if [ "${1:-}" != --guest ]; then
  runner=$2/tests/hil/uml_run.sh
  [ -x "$runner" ] || { echo "SKIPPED: $runner not found"; exit 77; }
  exec "$runner" --timeout 150 -- "$(readlink -f "$0")" --guest "$(readlink -f "$1")" "$(readlink -f "$2")"
fi
bin=$2 src=$3 out=${TH_HIL_TMPDIR:-/tmp}
candump -td -e vcan0,0:0,#FFFFFFFF > "$out/dump.log" 2>&1 &
dump=$!
sleep 0.3
"$bin" --config "$src/config/rigs/vcan.toml" --duration 12 --log "$out/rigsim.log" \
  --fault "1.5 emcy node=2 code=0x5000" --fault "1.6 bus-off" > "$out/rigsim.out" 2>&1 &
sim=$!
sleep 0.5
cansend vcan0 601#4000100000000000  # SDO upload 0x1000:00 from node 1
sleep 0.1
cansend vcan0 601#2B17100064000000  # 0x1017 = 100 ms on node 1
sleep 0.3
cansend vcan0 000#0100              # NMT start, all nodes
sleep 0.1
for cw in 0600 0700 0F00 0F00; do   # shutdown, switch on, enable operation: one SYNC each
  cansend vcan0 201#${cw}0000
  cansend vcan0 080#
  sleep 0.05
done
wait $sim
sim_rc=$?
"$bin" --config "$src/config/rigs/vcan.toml" --fault "0.2 die" > "$out/die.out" 2>&1
die_rc=$?
sleep 0.2
kill $dump
fail=0
expect() {  # expect <description> <grep -E pattern> [min count]
  local n
  n=$(grep -cE "$2" "$out/dump.log")
  if [ "$n" -lt "${3:-1}" ]; then echo "FAIL: $1 ($2: $n times)"; fail=1; else echo "ok: $1 ($n)"; fi
}
expect "boot-up of node 1" 'vcan0  701   \[1\]  00$'
expect "boot-up of node 2" 'vcan0  702   \[1\]  00$'
expect "boot-up of node 3" 'vcan0  703   \[1\]  00$'
expect "SDO upload of 0x1000 = 0x00020192" 'vcan0  581   \[8\]  43 00 10 00 92 01 02 00'
expect "SDO download response" 'vcan0  581   \[8\]  60 17 10 00 00 00 00 00'
expect "heartbeats of node 1" 'vcan0  701   \[1\]  (7F|05)' 5
expect "TPDO1 of each node" 'vcan0  18[123]   \[6\]' 12
expect "TPDO2 of node 3" 'vcan0  283   \[4\]' 4
expect "node 1 operation enabled (statusword x237)" 'vcan0  181   \[6\]  37 '
expect "scripted EMCY" 'vcan0  082   \[8\]  00 50 01'
expect "bus-off error frame" 'ERRORFRAME'
[ "$sim_rc" = 0 ] || { echo "FAIL: rigsim exit $sim_rc"; fail=1; }
[ "$die_rc" = 137 ] || { echo "FAIL: die fault: exit $die_rc (want 137, SIGKILL)"; fail=1; }
[ "$fail" = 0 ] || { echo "--- rigsim:"; cat "$out/rigsim.out" "$out/rigsim.log"; echo "--- bus:"; head -80 "$out/dump.log"; }
exit $fail
