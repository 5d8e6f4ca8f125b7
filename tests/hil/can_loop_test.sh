#!/usr/bin/env bash
# One hardware-in-the-loop scenario of the whole loop over CAN: builds the bundled liver's bank on the host, then
# boots a user-mode Linux guest with vcan0 where tensorhap-rigsim plays the three drives, tensorhapd runs
# config/rigs/vcan.toml, and candump's recording is checked (can_loop_guest.sh, candump_check.py; then, on the
# host, hil_can_replay: the bus's torque commands against the in-process controller).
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
# On the host, from the recording alone: the torque commands on the bus against the in-process controller fed with
# the bus's feedback (hil_can_replay), for the scenarios whose loop runs without faults.
case "$scenario" in
  startup|garbage)
    if [ $status = 0 ] || [ $status = 1 ]; then
      replay=("$build/tests/hil/hil_can_replay" --config "$out/hil.toml" --scene "$src/config/scenes/liver.toml"
              --bank "$work/liver.bank" --log "$out/bus.log")
      "${replay[@]}" --csv "$out/replay.csv" || status=1
      # The check must be able to fail: the same replay with the controller's torques scaled by 1.5 must not match.
      if "${replay[@]}" --scale-commands 1.5 > "$out/replay-scaled.out" 2>&1; then
        echo "FAILED: the replay with torques scaled by 1.5 matched the bus too: the check cannot tell"; status=1
      else
        echo "ok: the replay with torques scaled by 1.5 does not match ($(grep -m1 'first problem' "$out/replay-scaled.out"))"
      fi
    fi ;;
esac
echo "artefacts: $out (bus.log: the candump recording)"
exit $status
