#!/usr/bin/python3
"""Checks a `candump -l` recording of a tensorhapd <-> tensorhap-rigsim session against CANopen / CiA 402 rules,
from the recorded timestamps and frames alone (never from the programs' own claims).

  candump_check.py LOG startup --nodes 1,2,3
      NMT reset communication of each node before its boot-up; per node every SDO download is followed by an upload
      of the same object (read-back) and answered (no abort); NMT start of every node after all its SDO traffic;
      then, in RPDO1, the CiA 402 walk shutdown -> switch on -> enable operation, and TPDO1 statuswords reaching
      Operation enabled.
  candump_check.py LOG cyclic --nodes 1,2,3 --rate 1000 [--tolerance 0.25]
      SYNC at the loop rate (median period within tolerance), one RPDO1 per node per SYNC period, TPDO1 answers.
  candump_check.py LOG heartbeat-stop --nodes 1,2,3 --node 2 --timeout-ms 30 [--max-syncs 3]
      after node's last heartbeat + timeout, every node's RPDO1 carries quick stop (and zero torque) within
      max-syncs SYNC periods.
  candump_check.py LOG master-silent --nodes 1,2,3 --consumer-ms 60 [--margin-ms 40]
      after the master's last frame, each node reports the loss (EMCY 0x8130) within consumer time + margin.
  candump_check.py LOG bus-off --nodes 1,2,3 --at-ms T --max-syncs 3 [--recovered]
      the quick stop within max-syncs SYNCs of time T (when the bus-off error frame was injected), and, with
      --recovered, torque commands flowing again (Operation enabled statuswords) afterwards.
Prints one line per check ("ok: ..." / "FAILED: ...") and exits 1 if any failed, 2 on a bad log.
"""
import argparse
import statistics
import sys

SYNC = 0x080
NMT = 0x000


class Frame:
    __slots__ = ("t", "id", "data", "err")

    def __init__(self, t, can_id, data, err):
        self.t, self.id, self.data, self.err = t, can_id, data, err


def parse(path):
    frames = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                ts, _iface, payload = line.split()
                t = float(ts.strip("()"))
                ident, _, hexdata = payload.partition("#")
                can_id = int(ident, 16)
                err = len(ident) == 8 and can_id & 0x20000000 != 0
                if hexdata.startswith("R"):
                    continue
                data = bytes.fromhex(hexdata)
            except ValueError:
                print(f"{path}:{n}: not a candump -l line: {line!r}", file=sys.stderr)
                sys.exit(2)
            frames.append(Frame(t, can_id, data, err))
    if not frames:
        print(f"{path}: no frames recorded", file=sys.stderr)
        sys.exit(2)
    return frames


failed = False


def check(ok, what):
    global failed
    print(("ok: " if ok else "FAILED: ") + what)
    failed = failed or not ok
    return ok


def u16(d, i):
    return d[i] | d[i + 1] << 8


def i16(d, i):
    v = u16(d, i)
    return v - 0x10000 if v & 0x8000 else v


def op_enabled(sw):
    return sw & 0x6F == 0x27


def startup(frames, nodes):
    for node in nodes:
        reset = next((f for f in frames if f.id == NMT and f.data[:2] == bytes([0x82, node])), None)
        if not check(reset is not None, f"node {node}: NMT reset communication sent"):
            continue
        boot = next((f for f in frames if f.t >= reset.t and f.id == 0x700 + node and f.data[:1] == b"\x00"), None)
        check(boot is not None, f"node {node}: boot-up after the reset")
        reqs = [f for f in frames if f.id == 0x600 + node and len(f.data) == 8]
        resps = [f for f in frames if f.id == 0x580 + node and len(f.data) == 8]
        downloads = [k for k, f in enumerate(reqs) if f.data[0] >> 5 == 1]
        readback = all(k + 1 < len(reqs) and reqs[k + 1].data[0] >> 5 == 2 and reqs[k + 1].data[1:4] == reqs[k].data[1:4]
                       for k in downloads)
        check(len(downloads) >= 10 and readback,
              f"node {node}: {len(downloads)} SDO writes, each read back at once")
        aborts = [f for f in resps if f.data[0] == 0x80]
        check(not aborts, f"node {node}: no SDO abort from the drive" +
              (f" (abort {int.from_bytes(aborts[0].data[4:8], 'little'):#010x})" if aborts else ""))
        modes = [f for f in reqs if f.data[0] >> 5 == 1 and u16(f.data, 1) == 0x6060]
        check(bool(modes) and modes[-1].data[4] == 10, f"node {node}: 0x6060 = 10 (cyclic synchronous torque)")
        start = next((f for f in frames if f.id == NMT and f.data[:2] == bytes([0x01, node])), None)
        last_sdo = max((f.t for f in reqs + resps), default=0)
        check(start is not None and start.t >= last_sdo, f"node {node}: NMT start after its SDO configuration")
        cws = []
        for f in frames:
            if f.id == 0x200 + node and len(f.data) >= 2:
                cw = u16(f.data, 0) & 0x8F
                if not cws or cws[-1] != cw:
                    cws.append(cw)
        while cws and cws[0] == 0:
            cws.pop(0)
        check(cws[:3] == [0x06, 0x07, 0x0F], f"node {node}: controlwords {[hex(c) for c in cws[:3]]} = shutdown, "
              "switch on, enable operation")
        enabled = any(f.id == 0x180 + node and len(f.data) >= 2 and op_enabled(u16(f.data, 0)) for f in frames)
        check(enabled, f"node {node}: statusword reaches Operation enabled")


def syncs(frames):
    return [f for f in frames if f.id == SYNC and not f.err]


def cyclic(frames, nodes, rate, tol):
    s = syncs(frames)
    if not check(len(s) > 100, f"{len(s)} SYNC frames"):
        return
    periods = [b.t - a.t for a, b in zip(s, s[1:])]
    med = statistics.median(periods)
    check(abs(med * rate - 1) <= tol, f"median SYNC period {med * 1e3:.3f} ms at {rate:g} Hz (tolerance {tol:.0%})")
    span = s[-1].t - s[0].t
    for node in nodes:
        rpdo = [f for f in frames if f.id == 0x200 + node and s[0].t <= f.t <= s[-1].t]
        tpdo = [f for f in frames if f.id == 0x180 + node and s[0].t <= f.t <= s[-1].t]
        check(abs(len(rpdo) - (len(s) - 1)) <= 0.02 * len(s) + 2,
              f"node {node}: {len(rpdo)} RPDO1 for {len(s)} SYNCs over {span:.2f} s")
        # The simulator shares the guest's one slow CPU: it answers most SYNCs, not all (the master's PDO timeout
        # would catch a drive that stopped answering).
        check(len(tpdo) >= 0.8 * (len(s) - 1), f"node {node}: {len(tpdo)} TPDO1 answers to {len(s)} SYNCs")


def quick_stop_after(frames, nodes, t0, max_syncs, what):
    s = [f for f in syncs(frames) if f.t >= t0]
    limit = s[max_syncs].t if len(s) > max_syncs else float("inf")
    for node in nodes:
        qs = next((f for f in frames if f.t >= t0 and f.id == 0x200 + node and len(f.data) >= 4 and
                   u16(f.data, 0) & 0x86 == 0x02 and i16(f.data, 2) == 0), None)
        n = sum(1 for f in s if qs and f.t < qs.t)
        check(qs is not None and qs.t <= limit,
              f"node {node}: quick stop with zero torque {n} SYNC period(s) after {what}" if qs else
              f"node {node}: no quick stop after {what}")


def heartbeat_stop(frames, nodes, node, timeout_ms, max_syncs):
    hb = [f for f in frames if f.id == 0x700 + node and f.data[:1] != b"\x00"]
    if not check(bool(hb), f"node {node}: heartbeats recorded"):
        return
    # The silence: the last heartbeat before the longest gap.
    gaps = [(b.t - a.t, a) for a, b in zip(hb, hb[1:])] + [(frames[-1].t - hb[-1].t, hb[-1])]
    gap, last = max(gaps, key=lambda g: g[0])
    check(gap * 1e3 > timeout_ms, f"node {node}: silent for {gap * 1e3:.0f} ms (> {timeout_ms} ms timeout)")
    quick_stop_after(frames, nodes, last.t + timeout_ms / 1e3, max_syncs, f"node {node}'s heartbeat timeout")


def master_silent(frames, nodes, consumer_ms, margin_ms, master_id):
    # The drives' consumer time runs from the master's last heartbeat: the loss must be reported after it has
    # passed (not early) and within the margin (the guest's scheduling) after that.
    hb = [f for f in frames if f.id == 0x700 + master_id]
    if not check(bool(hb), "heartbeats from the master recorded"):
        return
    t_last = hb[-1].t
    for node in nodes:
        em = next((f for f in frames if f.t > t_last and f.id == 0x080 + node and len(f.data) == 8 and
                   u16(f.data, 0) == 0x8130), None)
        dt = (em.t - t_last) * 1e3 if em else None
        check(em is not None and consumer_ms <= dt <= consumer_ms + margin_ms,
              f"node {node}: heartbeat-loss EMCY 0x8130 {dt:.0f} ms after the master's last heartbeat "
              f"(consumer time {consumer_ms:g} ms, allowed up to {consumer_ms + margin_ms:g})" if em else
              f"node {node}: no EMCY 0x8130 after the master fell silent")


def bus_off(frames, nodes, at_ms, max_syncs, recovered):
    t0 = frames[0].t + at_ms / 1e3
    errs = [f for f in frames if f.err and f.t >= t0 - 0.5]
    t_err = errs[0].t if errs else t0
    quick_stop_after(frames, nodes, t_err, max_syncs, "the bus-off")
    if recovered:
        for node in nodes:
            again = any(f.t > t_err + 0.05 and f.id == 0x180 + node and op_enabled(u16(f.data, 0)) for f in frames)
            check(again, f"node {node}: Operation enabled again after the recovery")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log")
    p.add_argument("what", choices=["startup", "cyclic", "heartbeat-stop", "master-silent", "bus-off"])
    p.add_argument("--nodes", default="1,2,3")
    p.add_argument("--rate", type=float, default=1000)
    p.add_argument("--tolerance", type=float, default=0.25)
    p.add_argument("--node", type=int)
    p.add_argument("--timeout-ms", type=float, default=30)
    p.add_argument("--max-syncs", type=int, default=3)
    p.add_argument("--consumer-ms", type=float, default=60)
    p.add_argument("--margin-ms", type=float, default=40)
    p.add_argument("--master-id", type=int, default=100)
    p.add_argument("--at-ms", type=float, default=0)
    p.add_argument("--recovered", action="store_true")
    a = p.parse_args()
    nodes = [int(n) for n in a.nodes.split(",")]
    frames = parse(a.log)
    if a.what == "startup":
        startup(frames, nodes)
    elif a.what == "cyclic":
        cyclic(frames, nodes, a.rate, a.tolerance)
    elif a.what == "heartbeat-stop":
        heartbeat_stop(frames, nodes, a.node, a.timeout_ms, a.max_syncs)
    elif a.what == "master-silent":
        master_silent(frames, nodes, a.consumer_ms, a.margin_ms, a.master_id)
    else:
        bus_off(frames, nodes, a.at_ms, a.max_syncs, a.recovered)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
