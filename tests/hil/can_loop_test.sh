#!/usr/bin/env bash
# One hardware-in-the-loop scenario of the whole loop over CAN: builds the bundled liver's bank on the host, then
# boots a user-mode Linux guest with vcan0 where tensorhap-rigsim plays the three drives, tensorhapd runs
# config/rigs/vcan.toml, and candump's recording is checked (can_loop_guest.sh, candump_check.py).
#   can_loop_test.sh BUILD_DIR SOURCE_DIR SCENARIO      (scenarios: see can_loop_guest.sh)
#   TH_HIL_RATE=1000 ...                                the loop rate in the guest (default 100 Hz)
# Exit 77 (skip) only where user-mode Linux cannot start.
set -uo pipefail
build=$(cd "$1" && pwd) src=$(cd "$2" && pwd) scenario=$3
work=$(mktemp -d "${TMPDIR:-/tmp}/th-hil-can.XXXXXX")
trap 'rm -rf "$work"' EXIT
"$build/offline/tensorhap-build" build "$src/config/scenes/liver.toml" -o "$work/liver.bank" > /dev/null || exit 1
export TMPDIR=$work
# The recording and the programs' logs stay in the build tree (test artefacts).
out=$build/hil-artifacts/can-$scenario
mkdir -p "$build/hil-artifacts"
status=0
"$src/tests/hil/uml_run.sh" --timeout 150 -- \
  "$src/tests/hil/can_loop_guest.sh" "$scenario" "$build" "$src" "$work/liver.bank" "$out" "${TH_HIL_RATE:-100}" \
  < /dev/null || status=$?
echo "artefacts: $out (bus.log: the candump recording)"
exit $status
