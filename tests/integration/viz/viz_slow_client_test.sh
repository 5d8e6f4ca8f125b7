#!/usr/bin/env bash
# A browser that stops reading must not hold anything up: a raw client with a 4 kB receive buffer completes the
# WebSocket handshake and then never reads, while a normal client on the same gateway must still get the draws at
# the log's rate (60 Hz, played at --speed 4: 240/s) with every f_out_N equal to the log's; the stalled client's
# draws must have been coalesced (the gateway's summary line), and SIGTERM still ends the gateway with 0.
#   viz_slow_client_test.sh VIZ MKLOG WORKDIR
set -uo pipefail
viz=$1 mklog=$2 work=$3
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$work"
"$mklog" --out "$work/viz.lcm" >/dev/null || exit 1
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$viz" --log "$work/viz.lcm" --loop --speed 4 --port "$port" 2>"$work/viz.err" &
vizpid=$!
trap 'kill $vizpid 2>/dev/null || true' EXIT
for _ in $(seq 50); do curl -sf "http://127.0.0.1:$port/" -o /dev/null && break; sleep 0.1; done

python3 - "$port" <<'PY' &
import base64, os, socket, sys, time
s = socket.socket()
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: the window stays small
s.connect(("127.0.0.1", int(sys.argv[1])))
key = base64.b64encode(os.urandom(16)).decode()
s.sendall((f"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
           f"Sec-WebSocket-Protocol: tensorhap-viz\r\n\r\n").encode())
time.sleep(12)  # never reads
PY
stalled=$!
sleep 1
rc=0
node --no-warnings --experimental-websocket "$here/viz_ws_probe.mjs" --port "$port" --seconds 6 --source log \
  --min-draw-rate 150 --expect-log "$work/viz.lcm" || rc=1
kill $stalled 2>/dev/null
wait $stalled 2>/dev/null
kill -TERM $vizpid
wait $vizpid || { echo "FAIL tensorhap-viz exit code $?"; rc=1; }
trap - EXIT
summary=$(tail -1 "$work/viz.err")
echo "$summary"
coalesced=$(sed -n 's/.* \([0-9]*\) draws and .*/\1/p' <<<"$summary")
if [[ ${coalesced:-0} -gt 100 ]]; then
  echo "ok   the stalled client's draws were coalesced ($coalesced)"
else
  echo "FAIL no coalescing for the stalled client: $summary"; rc=1
fi
exit $rc
