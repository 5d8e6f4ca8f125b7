#!/usr/bin/env bash
# tensorhap-rigsim's one-line failures, on any kernel: bad arguments and configs exit 2, a bus that cannot be opened
# (no SocketCAN on the host, or no such interface) exits 1; each with exactly one line on stderr naming the cause.
#   cli_errors.sh <tensorhap-rigsim> <source dir>
set -uo pipefail
bin=$1 src=$2
cfg=$src/config/rigs/vcan.toml
fail=0
check() {  # check <expected rc> <expected text> -- args...
  local want_rc=$1 want=$2
  shift 3
  local out rc
  out=$("$bin" "$@" 2>&1 >/dev/null)
  rc=$?
  if [ "$rc" != "$want_rc" ] || [ "$(printf '%s\n' "$out" | wc -l)" != 1 ] || [[ "$out" != *"$want"* ]]; then
    echo "FAIL: $* -> rc $rc (want $want_rc), stderr: $out (want one line with: $want)"
    fail=1
  else
    echo "ok: $* -> $rc: $out"
  fi
}
check 2 "bad token 'nod=2'" -- --config "$cfg" --fault "2.0 heartbeat-stop nod=2"
check 2 "bad token 'explode'" -- --config "$cfg" --fault "1 explode"
check 2 "rig.can: missing" -- --config "$src/config/rigs/sim.toml"
check 2 "cannot open the rig file" -- --config /nonexistent.toml
check 2 "--nodes: bad token 'x'" -- --config "$cfg" --nodes 1,x
check 2 "node 9 is not in rig.can.node_ids" -- --config "$cfg" --nodes 9
check 2 "node 9 is not one of the simulated nodes" -- --config "$cfg" --fault "1 reboot node=9"
check 1 "nosuch0" -- --config "$cfg" --interface nosuch0 --duration 0.1
exit $fail
