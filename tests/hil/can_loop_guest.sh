#!/bin/sh
# Runs inside the user-mode Linux guest (tests/hil/uml_run.sh), on vcan0: tensorhap-rigsim as the three drives,
# tensorhapd over CAN on config/rigs/vcan.toml, candump recording the bus; then candump_check.py judges the
# recording. One scenario per call:
#   can_loop_guest.sh SCENARIO BUILD_DIR SOURCE_DIR BANK OUT_DIR RATE_HZ   (OUT_DIR: the recording and logs, kept)
#   startup          start-up sequence and cyclic exchange at the loop rate, a clean run (no faults)
#   heartbeat-stop   node 2 stops its heartbeat: every drive quick-stopped within 3 SYNC periods of the timeout
#   kill-master      tensorhapd gets SIGKILL: every drive reports the loss (EMCY 0x8130) within its consumer time
#   bus-off          an injected bus-off: quick stop within 3 SYNC periods, then (bus_off_recovery = "restart")
#                    the drives come back
#   garbage          10000 random frames (cangen) on ids no node uses, during the run: ignored, no fault, no crash
# Output: the programs' logs and the checker's lines; exit status 0 when every check passed.
set -u
scenario=$1 build=$2 src=$3 bank=$4 work=$5 rate=$6
rm -rf "$work"
mkdir -p "$work"
cd "$work" || exit 1
cfg=$src/config/rigs/vcan.toml
scene=$src/config/scenes/liver.toml
check=$src/tests/hil/candump_check.py
rigsim=$build/apps/tensorhap-rigsim
daemon=$build/apps/tensorhapd

# POSIX shared memory (tensorhapd's telemetry) needs a tmpfs on /dev/shm; the guest's own mount, not the host's.
mountpoint -q /dev/shm 2>/dev/null || { mkdir -p /dev/shm && mount -t tmpfs -o mode=1777 tmpfs /dev/shm; } ||
  echo "warning: could not mount /dev/shm"

# The recorder runs SCHED_FIFO above tensorhapd's loop, so that it keeps every frame (it only wakes for frames).
chrt -f 85 candump -r 8388608 -L vcan0,0:0,#FFFFFFFF > bus.log 2> candump.err &
dump=$!
sleep 0.2

# The guest has one CPU and system calls cost tens of microseconds: 1 kHz with three drives (14 frames per ms, each
# sent once and read by three sockets) saturates it, and the simulator answers only a few SYNCs. The HIL tests check
# function and the order of reactions, not latency (that is measured on the host), at RATE_HZ (can_loop_test.sh:
# TH_HIL_RATE, default 100 Hz).
duration=3
faults=""
# Heartbeat and PDO timeouts with room for the guest's scheduling (its one CPU runs the daemon, the simulator and
# candump, and the host may be busy too): the drives watch the master for 400 ms, the master the drives for 200 ms
# and their TPDOs for 10 SYNC periods. The scenarios measure the reactions from these timeouts.
master_timeout=400 drive_timeout=200
# And the guest's timing is not the rig PC's: an overrun streak there is the guest's, not a finding (the loop's
# overrun fault is tested on the host), so it only faults after 100 in a row here. Memory is not locked: the guest
# kernel does not preempt a long mlockall, which stalls every process in it (the drives too) for ~0.1 s.
sed -e "s/^rate_hz = .*/rate_hz = $rate.0/" -e "s/^overrun_fault_streak = .*/overrun_fault_streak = 100/" \
    -e "s/^lock_memory = .*/lock_memory = false/" -e "s/^\\[rig.can\\]/[rig.can]\\npdo_timeout_cycles = 10/" \
    -e "s/^master_heartbeat_timeout_ms = [0-9]*/master_heartbeat_timeout_ms = $master_timeout/" \
    -e "s/^drive_heartbeat_timeout_ms = [0-9]*/drive_heartbeat_timeout_ms = $drive_timeout/" "$cfg" > hil.toml
# The dead-man (rigsim's [rig.sim] enable, in drive 1's statusword) is pressed afresh a few times after the start-up
# (which takes 1 to 2 s here): the safety stage arms only on a fresh press, and a device that never goes live
# commands no torque, which would leave the torque replay (hil_can_replay) nothing to compare.
sed -i 's/^enable = .*/enable = [[2.0, 2.2], [2.6, 2.8], [3.2, inf]]/' hil.toml
grep -q '^enable = \[\[2.0' hil.toml || { echo "could not set the dead-man schedule in hil.toml"; exit 1; }
case "$scenario" in
  startup) duration=4 ;;
  heartbeat-stop) faults="--fault '1.5 heartbeat-stop node=2'" ;;
  garbage) faults="--fault '3.0 garbage node=2 count=20' --fault '6.0 garbage node=2 count=20'"; duration=12 ;;
  bus-off)
    faults="--fault '1.5 bus-off' --fault '1.7 error-active'"
    sed -i 's/^bus_off_recovery = .*/bus_off_recovery = "restart"/' hil.toml
    duration=4 ;;
esac
for k in "rate_hz = $rate.0" "overrun_fault_streak = 100" "lock_memory = false" "pdo_timeout_cycles = 10" "master_heartbeat_timeout_ms = $master_timeout" "drive_heartbeat_timeout_ms = $drive_timeout"; do
  grep -q "^$k" hil.toml || { echo "could not set $k in hil.toml"; exit 1; }
done
extra_cfg=$work/hil.toml
eval "\"$rigsim\" --config \"$extra_cfg\" --duration $((duration + 3)) --log rigsim.log $faults" > rigsim.out 2>&1 &
sim=$!
sleep 0.3

"$daemon" --config "$extra_cfg" --scene "$scene" --bank "$bank" --duration $duration --out session \
  --realtime ignore > daemon.out 2>&1 &
daemon_pid=$!
t_start=$(date +%s.%N)
status=0
case "$scenario" in
  kill-master)
    sleep 2
    kill -KILL $daemon_pid
    wait $daemon_pid 2>/dev/null
    sleep 0.5 ;;
  garbage)
    sleep 2.0  # the start-up is over
    # 10000 frames of random length and data on ids that are no object of this network (a CANopen bus cannot
    # survive random frames on its NMT, SYNC or PDO ids: no master can tell them from real ones): the kernel
    # filters drop them. Malformed frames on node 2's own ids come from the simulator's garbage fault.
    tx0=$(cat /sys/class/net/vcan0/statistics/tx_packets)
    for id in 123 456 5FF 6A0 7E5; do
      # ~1 kHz: what the guest's one CPU carries next to the loop and the simulator (a faster flood starves the
      # simulator of CPU, which a real drive would not be, and its heartbeats stop). At the lowest priority, for
      # the same reason: the simulated drives share this CPU with the generator, real ones have their own.
      nice -n 19 cangen vcan0 -g 1 -p 10 -I $id -L r -D r -n 2000 2>> cangen.err || echo "cangen failed: $(cat cangen.err)"
    done
    sent=$(( $(cat /sys/class/net/vcan0/statistics/tx_packets) - tx0 ))
    wait $daemon_pid; status=$? ;;
  *)
    wait $daemon_pid; status=$? ;;
esac
sleep 0.3
kill $sim 2>/dev/null
wait $sim 2>/dev/null
kill $dump 2>/dev/null
wait $dump 2>/dev/null

echo "--- tensorhapd (exit $status)"; cat daemon.out
echo "--- tensorhap-rigsim"; cat rigsim.out; [ -f rigsim.log ] && tail -n 40 rigsim.log
echo "--- bus: $(wc -l < bus.log) frames recorded"
fail=0
run_check() { /usr/bin/python3 "$check" bus.log "$@" || fail=1; }
run_check startup --nodes 1,2,3
case "$scenario" in
  startup)
    run_check cyclic --nodes 1,2,3 --rate $rate
    grep -q '"faults": "none"' session/summary.json || { echo "FAILED: faults in a clean run"; fail=1; }
    [ $status = 0 ] || { echo "FAILED: tensorhapd exit $status"; fail=1; } ;;
  heartbeat-stop)
    run_check heartbeat-stop --nodes 1,2,3 --node 2 --timeout-ms $drive_timeout --max-syncs 3 ;;
  kill-master)
    run_check master-silent --nodes 1,2,3 --consumer-ms $master_timeout --margin-ms 80 ;;
  bus-off)
    run_check bus-off --nodes 1,2,3 --at-ms 1000 --max-syncs 3 --recovered ;;
  garbage)
    run_check cyclic --nodes 1,2,3 --rate $rate
    n=$(grep -Ec ' (123|456|5FF|6A0|7E5)#' bus.log)
    echo "vcan0 carried $sent frames while cangen ran; candump recorded $n of the random ones"
    [ "$sent" -ge 10000 ] || { echo "FAILED: only $sent frames on the bus while cangen ran (10000 expected)"; fail=1; }
    grep -q '"faults": "none"' session/summary.json || { echo "FAILED: the random frames caused a fault"; fail=1; }
    bad=$(sed -n 's/.*malformed \([0-9]*\).*/\1/p' session/summary.json)
    echo "tensorhapd counted ${bad:-no} malformed frames (the simulator's garbage on node 2's ids)"
    [ "${bad:-0}" -gt 0 ] || { echo "FAILED: the malformed frames were not counted"; fail=1; }
    [ $status = 0 ] || { echo "FAILED: tensorhapd exit $status"; fail=1; } ;;
esac
exit $fail
