#!/usr/bin/env bash
# Runs one command inside a user-mode Linux (UML) guest that has SocketCAN and an up vcan0, and passes its output
# and exit code back out. The host kernel has no CAN; the guest's root is the host's whole file system (hostfs),
# so build outputs run as they are, from the same working directory.
#
#   tests/hil/uml_run.sh [--timeout S] [--txqueuelen N] [--mem M] [--keep] -- COMMAND [ARG...]
#
#   --timeout S     wall-clock limit for the whole guest, boot included (default 120 s, env TH_UML_TIMEOUT)
#   --txqueuelen N  txqueuelen of vcan0 (default: the driver's), env TH_UML_TXQUEUELEN
#   --mem M         guest memory (default 512M)
#   --keep          keep the temporary directory (also env TH_UML_KEEP=1), e.g. to read the console log
#
# Exit code: the guest command's. 77 (ctest SKIP_RETURN_CODE) with "SKIPPED: user-mode Linux could not start:
# <reason>" only when the guest never reached its init script (no linux.uml, or UML refused to start on this
# host). A broken install (linux.uml without its CAN modules, no insmod or ip), a guest whose CAN setup failed and
# a timeout are failures (1, or 124 for a timeout).
#
# Inside the guest: the command's stdin is /dev/null, TH_HIL_TMPDIR is a scratch directory on the host file
# system, GTEST_* variables are passed through. Safe to run in parallel: every run has its own temporary
# directory, UML id (umid) and uml_dir, so instances share no state. Works without a terminal.
set -uo pipefail

skip() {
  echo "SKIPPED: user-mode Linux could not start: $*"
  exit 77
}

timeout_s=${TH_UML_TIMEOUT:-120}
txqueuelen=${TH_UML_TXQUEUELEN:-}
mem=512M
keep=${TH_UML_KEEP:-0}
while [ $# -gt 0 ]; do
  case "$1" in
    --timeout) timeout_s=$2; shift 2 ;;
    --txqueuelen) txqueuelen=$2; shift 2 ;;
    --mem) mem=$2; shift 2 ;;
    --keep) keep=1; shift ;;
    --) shift; break ;;
    -*) echo "uml_run.sh: unknown option $1" >&2; exit 2 ;;
    *) break ;;
  esac
done
[ $# -gt 0 ] || { echo "usage: uml_run.sh [--timeout S] [--txqueuelen N] [--mem M] [--keep] -- COMMAND [ARG...]" >&2; exit 2; }
case "$timeout_s" in ''|*[!0-9]*) echo "uml_run.sh: --timeout must be whole seconds" >&2; exit 2 ;; esac
case "$txqueuelen" in *[!0-9]*) echo "uml_run.sh: --txqueuelen must be a number" >&2; exit 2 ;; esac

uml=${TH_UML_KERNEL:-$(command -v linux.uml || true)}
[ -n "$uml" ] && [ -x "$uml" ] || skip "linux.uml not found (Debian package user-mode-linux; scripts/setup installs it)"
# The modules must match the UML kernel; Debian ships them under /usr/lib/uml/modules/<version>/.
kver=$("$uml" --version 2>/dev/null | tail -n 1 | tr -d '[:space:]')
moddir=/usr/lib/uml/modules/$kver
if [ -z "$kver" ] || [ ! -d "$moddir" ]; then
  moddir=$(find /usr/lib/uml/modules -mindepth 1 -maxdepth 1 -type d 2>/dev/null | sort | tail -n 1)
fi
# linux.uml is there, so these are a broken installation, not a host that cannot run UML: fail, do not skip.
broken() {
  echo "uml_run.sh: $*" >&2
  exit 1
}
[ -n "$moddir" ] && [ -f "$moddir/kernel/net/can/can.ko" ] || broken "no UML kernel modules with CAN under /usr/lib/uml/modules"
command -v insmod >/dev/null || broken "insmod not found (package kmod)"
command -v ip >/dev/null || broken "ip not found (package iproute2)"

tmp=$(mktemp -d "${TMPDIR:-/tmp}/th-uml.XXXXXXXX") || skip "mktemp failed"
cleanup() {
  if [ "$keep" = 1 ]; then echo "uml_run.sh: kept $tmp" >&2; else rm -rf "$tmp"; fi
}
trap cleanup EXIT
mkdir -p "$tmp/scratch" "$tmp/uml"

# The guest's init (PID 1). Quoted with %q so any command line survives; it must end in poweroff, never exit.
# shellcheck disable=SC2016  # the single-quoted lines are the guest's script, expanded there
{
  echo '#!/bin/sh'
  echo 'export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8'
  printf 'T=%q\n' "$tmp"
  printf 'M=%q\n' "$moddir"
  printf 'TXQ=%q\n' "$txqueuelen"
  printf 'CWD=%q\n' "$PWD"
  echo 'mount -t proc proc /proc; mount -t sysfs sysfs /sys'
  echo 'echo booted > "$T/booted"'
  echo 'setup() {'
  echo '  for m in net/can/can.ko net/can/can-raw.ko drivers/net/can/dev/can-dev.ko drivers/net/can/vcan.ko net/sched/sch_tbf.ko; do'
  echo '    insmod "$M/kernel/$m" || { echo "insmod $m failed"; return 1; }'
  echo '  done'
  echo '  ip link add dev vcan0 type vcan || return 1'
  echo '  if [ -n "$TXQ" ]; then ip link set vcan0 txqueuelen "$TXQ" || return 1; fi'
  echo '  ip link set vcan0 up || return 1'
  echo '}'
  echo 'if setup > "$T/setup.log" 2>&1; then'
  echo '  export TH_HIL_TMPDIR="$T/scratch"'
  for v in $(compgen -e | grep '^GTEST_' || true); do printf 'export %s=%q\n' "$v" "${!v}"; done
  echo '  cd "$CWD" || cd /'
  printf '  %s\n' "$(printf '%q ' "$@")< /dev/null > \"\$T/output\" 2>&1"
  echo '  echo $? > "$T/rc.tmp"'
  echo 'else'
  echo '  echo setup > "$T/setup_failed"'
  echo 'fi'
  echo 'mv "$T/rc.tmp" "$T/rc" 2>/dev/null'
  echo 'sync'
  echo 'poweroff -f'
} > "$tmp/init.sh"
chmod +x "$tmp/init.sh"

# umid + uml_dir: this instance's own control directory (the default ~/.uml is shared between instances).
# TMPDIR: where UML creates (and unlinks) its memory file. stdin /dev/null, the console to a file: no terminal.
umid="th-$$-${tmp##*.}"
start=$(date +%s)
TMPDIR="$tmp" timeout -k 10 "$timeout_s" "$uml" mem="$mem" umid="$umid" uml_dir="$tmp/uml" \
  root=/dev/root rootfstype=hostfs rootflags=/ rw init="$tmp/init.sh" con=null con0=fd:0,fd:1 \
  < /dev/null > "$tmp/console.log" 2>&1
uml_rc=$?
elapsed=$(( $(date +%s) - start ))

if [ ! -f "$tmp/booted" ]; then
  reason=$(grep -v '^\s*$' "$tmp/console.log" | tail -n 3 | tr '\n' ' ' | cut -c1-300)
  [ "$uml_rc" = 124 ] && reason="no init after ${timeout_s} s; $reason"
  skip "linux.uml exited with $uml_rc before running init: ${reason:-no output}"
fi
if [ -f "$tmp/setup_failed" ]; then
  echo "uml_run.sh: the guest started but CAN setup failed:"
  cat "$tmp/setup.log"
  exit 1
fi
[ -f "$tmp/output" ] && cat "$tmp/output"
if [ ! -f "$tmp/rc" ]; then
  if [ "$uml_rc" = 124 ] || [ "$uml_rc" = 137 ]; then
    echo "uml_run.sh: TIMEOUT: the guest command did not finish within ${timeout_s} s (boot included)"
    exit 124
  fi
  echo "uml_run.sh: the guest stopped without the command's exit code (linux.uml exit $uml_rc); console tail:"
  tail -n 20 "$tmp/console.log"
  exit 1
fi
rc=$(cat "$tmp/rc")
echo "uml_run.sh: guest command exited $rc after ${elapsed} s (boot included)" >&2
exit "$rc"
