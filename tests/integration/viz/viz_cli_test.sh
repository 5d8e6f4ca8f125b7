#!/usr/bin/env bash
# tensorhap-viz's command line: every bad argument, busy port, bad www directory or unreadable log file is one line
# on stderr and exit code 1; a healthy gateway serves the page and ends with 0 on SIGTERM.
#   viz_cli_test.sh VIZ MKLOG WORKDIR
set -uo pipefail
viz=$1 mklog=$2 work=$3
mkdir -p "$work"
fails=0 passes=0

# expect_fail WHAT PATTERN ARGS...: exit 1, exactly one line on stderr, matching PATTERN.
expect_fail() {
  local what=$1 pattern=$2
  shift 2
  local err rc
  err=$(timeout 10 "$viz" "$@" 2>&1 >/dev/null)
  rc=$?
  if [[ $rc -eq 1 && $(printf '%s\n' "$err" | wc -l) -eq 1 && $err =~ $pattern ]]; then
    echo "ok   $what: $err"
    passes=$((passes + 1))
  else
    echo "FAIL $what: exit $rc, stderr: $err"
    fails=$((fails + 1))
  fi
}

free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

"$mklog" --out "$work/ok.lcm" --duration 2 >/dev/null || { echo "FAIL mklog"; exit 1; }
printf 'not a log\n' >"$work/junk.lcm"

expect_fail "missing log" "cannot open: No such file or directory" --log "$work/nope.lcm"
expect_fail "not a log" "not an LCM log file" --log "$work/junk.lcm"
expect_fail "bad speed" "speed must be a positive number" --log "$work/ok.lcm" --speed 0
expect_fail "unknown option" "tensorhap-viz: .*(--nope|nope)" --nope
expect_fail "--speed without --log" "requires --log|--log" --speed 2
expect_fail "--lcm-url with --log" "excludes" --log "$work/ok.lcm" --lcm-url memq://
expect_fail "bad port" "--port 70000: not in 1..65535" --log "$work/ok.lcm" --port 70000
expect_fail "bad bind address" "--bind 999.1.1.1: not an IPv4 address" --log "$work/ok.lcm" --bind 999.1.1.1
mkdir -p "$work/empty-www"
expect_fail "www without index.html" "no index.html" --log "$work/ok.lcm" --www "$work/empty-www" --port "$(free_port)"
expect_fail "bad LCM URL" "cannot open LCM URL" --lcm-url "nosuchprovider://" --port "$(free_port)"

# A busy port: hold it with a listening socket for the duration of the call.
port=$(free_port)
rm -f "$work/held"
python3 -c "import socket,time; s=socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1); s.bind(('127.0.0.1',$port)); s.listen(); open('$work/held','w').close(); time.sleep(20)" &
holder=$!
for _ in $(seq 100); do [[ -e $work/held ]] && break; sleep 0.1; done  # listening (a busy machine starts slowly)
expect_fail "busy port" "cannot listen on 127.0.0.1:$port: Address already in use" --log "$work/ok.lcm" --port "$port"
kill "$holder" 2>/dev/null
wait "$holder" 2>/dev/null

# Healthy: serves index.html and three.js, then SIGTERM -> exit 0 with the summary line.
port=$(free_port)
"$viz" --log "$work/ok.lcm" --port "$port" 2>"$work/viz.err" &
pid=$!
ok=0
for _ in $(seq 50); do
  if curl -sf "http://127.0.0.1:$port/" -o "$work/served.html" 2>/dev/null; then ok=1; break; fi
  sleep 0.1
done
if [[ $ok -eq 1 ]] && grep -q "tensorhap-viz" "$work/served.html" &&
   curl -sf "http://127.0.0.1:$port/three/three.module.js" -o /dev/null; then
  echo "ok   serves the page and three.js"; passes=$((passes + 1))
else
  echo "FAIL serving the page"; fails=$((fails + 1))
fi
sleep 2.5  # the 2 s log plays to its end
kill -TERM "$pid"
wait "$pid"
rc=$?
if [[ $rc -eq 0 ]] && grep -q "log played: .* events in 1 pass" "$work/viz.err" && grep -q "0 undecodable" "$work/viz.err"; then
  echo "ok   SIGTERM -> exit 0, log played once, all decoded"; passes=$((passes + 1))
else
  echo "FAIL exit $rc: $(cat "$work/viz.err")"; fails=$((fails + 1))
fi

echo "$passes passed, $fails failed"
[[ $fails -eq 0 ]]
