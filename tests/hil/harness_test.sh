#!/usr/bin/env bash
# Self-test of uml_run.sh, run as two guests at once (as under ctest -j): the guest command's exit code, stdout and
# stderr come out; --txqueuelen reaches vcan0, which is up; TH_HIL_TMPDIR exists; the command's stdin is at EOF.
# Exits 77 (skip) when uml_run.sh says user-mode Linux cannot start here.
set -u
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d "${TMPDIR:-/tmp}/th-uml-selftest.XXXXXX")
trap 'rm -rf "$work"' EXIT
export TMPDIR=$work  # the guests' temporary directories go under $work, so leftovers can be found below

"$here/uml_run.sh" --timeout 60 --txqueuelen 7 -- sh -c \
  'echo "txqueuelen=$(cat /sys/class/net/vcan0/tx_queue_len)"; ip -br link show vcan0; echo to-stderr >&2; exit 3' \
  < /dev/null > "$work/a" 2>&1 &
pa=$!
"$here/uml_run.sh" --timeout 60 -- sh -c \
  'test -d "$TH_HIL_TMPDIR" && echo scratch-ok; if read -r line; then echo "stdin: $line"; else echo stdin-eof; fi' \
  < /dev/null > "$work/b" 2>&1 &
pb=$!
wait $pa; ra=$?
wait $pb; rb=$?
echo "--- guest a (exit $ra)"; cat "$work/a"
echo "--- guest b (exit $rb)"; cat "$work/b"
if [ $ra = 77 ] || [ $rb = 77 ]; then
  grep -h '^SKIPPED: user-mode Linux could not start: ' "$work/a" "$work/b" | head -n 1
  exit 77
fi

fail=0
check() {  # check <description> <command...>
  local what=$1; shift
  if "$@"; then echo "ok: $what"; else echo "FAILED: $what"; fail=1; fi
}
check "exit code 3 passed out" test "$ra" = 3
check "txqueuelen 7 set on vcan0" grep -q '^txqueuelen=7$' "$work/a"
check "vcan0 is up" grep -Eq '^vcan0 +(UP|UNKNOWN)' "$work/a"
check "stderr passed out" grep -q '^to-stderr$' "$work/a"
check "exit code 0 passed out" test "$rb" = 0
check "scratch directory exists" grep -q '^scratch-ok$' "$work/b"
check "stdin is /dev/null" grep -q '^stdin-eof$' "$work/b"
check "no guest left running" test -z "$(pgrep -f "$work/" || true)"
check "temporary directories removed" test -z "$(find "$work" -mindepth 1 -maxdepth 1 -name 'th-uml.*')"
exit $fail
