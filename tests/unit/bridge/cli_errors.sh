#!/usr/bin/env bash
# tensorhap-bridge's failures before it starts: exit 1 and one line on stderr naming the file or the problem
# (CLI11 adds "Run with --help" to a usage error). A missing tensorhapd is not one of them.
#   cli_errors.sh <tensorhap-bridge> <source dir>
set -uo pipefail
bin=$1 src=$2
rig=$src/config/rigs/sim.toml scene=$src/config/scenes/liver.toml
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
check() {  # check <lines: 1 or any> <expected text> -- args...
  local lines=$1 want=$2
  shift 3
  local out rc
  out=$("$bin" "$@" 2>&1 >/dev/null)
  rc=$?
  if [ "$rc" != 1 ] || { [ "$lines" = 1 ] && [ "$(printf '%s\n' "$out" | wc -l)" != 1 ]; } || [[ "$out" != *"$want"* ]]; then
    echo "FAIL: $* -> rc $rc (want 1), stderr: $out (want $lines line(s) with: $want)"
    fail=1
  else
    echo "ok: $* -> $rc: $out"
  fi
}
printf 'not a bank' > "$tmp/junk.bank"
check 1 "/nonexistent.bank" -- --config "$rig" --scene "$scene" --bank /nonexistent.bank
check 1 "$tmp/junk.bank" -- --config "$rig" --scene "$scene" --bank "$tmp/junk.bank"
check 1 "/nonexistent.toml: cannot open the rig file" -- --config /nonexistent.toml --scene "$scene"
check any "--config is required" -- --scene "$scene"
check any "--rate: Value -1 not in range 0" -- --config "$rig" --scene "$scene" --rate -1
check 1 "$tmp/no/stats.json: cannot write" -- --config "$rig" --scene "$scene" --bank /dev/null --stats-json "$tmp/no/stats.json"
exit $fail
