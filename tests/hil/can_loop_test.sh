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
run_guest() {
  status=0
  "$src/tests/hil/uml_run.sh" --timeout 150 -- \
    "$src/tests/hil/can_loop_guest.sh" "$scenario" "$build" "$src" "$work/liver.bank" "$out" "${TH_HIL_RATE:-100}" \
    < /dev/null || status=$?
}
# The whole guest stalled: every drive's heartbeat lost at the same millisecond (the drives run in one process next
# to tensorhapd in a user-mode Linux on a shared host). A drive that really stops is one node, at its own time.
guest_stalled() {
  local line times
  line=$(grep -m1 '^  rig can: .*heartbeat lost' "$out/daemon.out" 2>/dev/null) || return 1
  times=$(grep -o '\[node [0-9]*: [^]]* at [0-9]* ms\]' <<< "$line" | sed 's/.* at \([0-9]*\) ms\]/\1/' | sort -u)
  [ "$(grep -c 'heartbeat lost' <<< "$(grep -o '\[node [^]]*\]' <<< "$line")")" -ge 2 ] && [ "$(wc -l <<< "$times")" = 1 ]
}
run_guest
# Only for the scenarios that must run without a fault, and only once: a retried run must pass on its own.
if [ $status != 0 ] && { [ "$scenario" = startup ] || [ "$scenario" = garbage ]; } && guest_stalled; then
  echo "RETRY: the guest stalled (every drive's heartbeat lost at once: $(grep -m1 '^  rig can:' "$out/daemon.out" |
    grep -o '\[node [^]]*\]' | tr '\n' ' ')); its artefacts are in $out-stalled; running the scenario once more"
  rm -rf "$out-stalled"; mv "$out" "$out-stalled"
  run_guest
fi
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
