#!/usr/bin/python3
"""tensorhap-bench latency: the real loop's wake-up jitter and per-stage compute next to cyclictest.

Runs tensorhapd (the simulated rig and the demo scene: config/rigs/sim.toml over config/scenes/liver.toml, the
scripted press-hold-slide-release session) for --seconds at each --rates, and right after each run cyclictest
(rt-tests) with the same SCHED_FIFO priority, interval and CPU, once on an idle machine and once under a load
(stress-ng: CPU, cache and memory workers pinned to the other CPUs, or to the same one on a 1-CPU machine). Each
figure comes from the run itself: tensorhapd's per-tick trace (trace.csv: wake_jitter_us and the stage columns) and
cyclictest's 1 us histogram. Timings are reported, never asserted; the exit status is non-zero only on errors
(a program failing, a trace with missing ticks, an unreadable cyclictest output).

Writes to --out (default <build-dir>/bench/latency), each file through a temporary file and a rename:
  latency.csv        one row per (rate, load, source, metric): n, min, p50, p99, p99.9, max in us, overruns, skipped;
                     metrics: wake_latency (against the natural deadline, comparable with cyclictest's),
                     wake_jitter_served_deadline (against the deadline a late tick served), <stage>_compute
  histogram.csv      wake-up latency histograms, 1 us bins: rate, load, source, bin_us, count
  latency_<rate>.png the two histograms (ours, cyclictest) per load, log counts
  stages.png         per-stage compute p50 and p99.9 per rate and load
  latency.json       everything above plus the machine (CPU, kernel, preemption model, governor, virtualization)
  latency.md         the tables docs/benchmarks.md quotes
Run it as root (SCHED_FIFO, mlock): otherwise tensorhapd falls back to SCHED_OTHER and it says so.
"""
import argparse
import csv
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

STAGES = ["read", "kinematics", "contact", "safety", "write", "total"]
HIST_MAX_US = 2000  # cyclictest -h: 1 us bins up to here; beyond, only the overflow count and the max


def fail(msg):
    sys.exit(f"tensorhap-bench latency: error: {msg}")


def atomic_write(path, data):
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-" + os.path.basename(path))
    with os.fdopen(fd, "w") as f:
        f.write(data)
    os.replace(tmp, path)


def percentile(sorted_xs, q):
    """Nearest-rank percentile of a sorted list (q in [0, 1])."""
    k = max(0, min(len(sorted_xs) - 1, math.ceil(q * len(sorted_xs)) - 1))
    return sorted_xs[k]


def summarize(xs):
    s = sorted(xs)
    return {"n": len(s), "min": s[0], "p50": percentile(s, 0.5), "p99": percentile(s, 0.99),
            "p999": percentile(s, 0.999), "max": s[-1]}


def hist_percentile(hist, n, q):
    """Nearest-rank percentile from a 1 us histogram {bin: count}; None when it falls in the overflow."""
    target = math.ceil(q * n)
    acc = 0
    for b in sorted(hist):
        acc += hist[b]
        if acc >= target:
            return float(b)
    return None


def read_file(path, default=""):
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return default


def machine():
    cpu, flags = "", ""
    for line in read_file("/proc/cpuinfo").splitlines():
        if line.startswith("model name") and not cpu:
            cpu = line.split(":", 1)[1].strip()
        if line.startswith("flags") and not flags:
            flags = line.split(":", 1)[1]
    vm = container = ""
    if shutil.which("systemd-detect-virt"):
        vm = subprocess.run(["systemd-detect-virt", "--vm"], capture_output=True, text=True).stdout.strip()
        container = subprocess.run(["systemd-detect-virt", "--container"], capture_output=True, text=True).stdout.strip()
    if vm in ("", "none"):
        vm = "a hypervisor (cpuinfo)" if " hypervisor" in flags else "none"
    virt = f"VM: {vm}" + (f", container: {container}" if container not in ("", "none") else "")
    u = platform.uname()
    if read_file("/sys/kernel/realtime") == "1" or "PREEMPT_RT" in u.version:
        preempt = "PREEMPT_RT"
    elif "PREEMPT_DYNAMIC" in u.version:
        preempt = "PREEMPT_DYNAMIC (not RT)"
    elif "PREEMPT" in u.version:
        preempt = "PREEMPT (not RT)"
    else:
        preempt = "no preemption"
    mem_kb = 0
    for line in read_file("/proc/meminfo").splitlines():
        if line.startswith("MemTotal:"):
            mem_kb = int(line.split()[1])
    return {"cpu": cpu, "cpus": os.cpu_count(), "memory_GiB": round(mem_kb / 2**20, 1), "kernel": u.release,
            "kernel_version": u.version, "preemption": preempt, "virtualization": virt,
            "governor": read_file("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor", "n/a (no cpufreq)"),
            "isolated_cpus": read_file("/sys/devices/system/cpu/isolated") or "none",
            "loadavg_start": read_file("/proc/loadavg")}


# A benchmark measures the tail; it must not stop at it. The overrun fault (a streak of overruns latches it, the
# force goes to zero and tensorhapd exits 2) is set out of reach: a 4 kHz run on a VM whose timer stalls for 2.5 ms
# meets the rig file's streak of 3. Every run still reports its overruns and skipped deadlines.
OVERRUN_FAULT_STREAK = 1_000_000_000


def rig_config(src, rate, cpu, priority, telemetry, out_path):
    """A copy of the rig config with the [realtime] rate, CPU and priority, the overrun fault out of reach, and a
    telemetry name of our own."""
    section, out, seen, realtime_at = None, [], set(), None
    for line in open(src).read().splitlines():
        m = re.match(r"^\s*\[([^\]]+)\]\s*(#.*)?$", line)
        if m:
            section = m.group(1).strip()
            if section == "realtime":
                realtime_at = len(out)
        key = re.match(r"^\s*([A-Za-z_]+)\s*=", line)
        if key and section == "realtime" and key.group(1) in ("rate_hz", "cpu", "priority", "overrun_fault_streak"):
            v = {"rate_hz": f"{rate:.1f}", "cpu": str(cpu), "priority": str(priority),
                 "overrun_fault_streak": str(OVERRUN_FAULT_STREAK)}[key.group(1)]
            line = f"{key.group(1)} = {v}"
            seen.add(key.group(1))
        if key and section == "telemetry" and key.group(1) == "name":
            line = f'name = "{telemetry}"'
            seen.add("telemetry")
        out.append(line)
    if "overrun_fault_streak" in seen:
        seen.remove("overrun_fault_streak")
    elif realtime_at is not None:
        out.insert(realtime_at + 1, f"overrun_fault_streak = {OVERRUN_FAULT_STREAK}")
    if seen != {"rate_hz", "cpu", "priority", "telemetry"}:
        fail(f"{src}: expected [realtime] rate_hz, cpu, priority and [telemetry] name to override, found "
             f"only {sorted(seen)}")
    atomic_write(out_path, "\n".join(out) + "\n")


class Load:
    """stress-ng on the CPUs other than the loop's (CPU, cache and memory workers): the 'stress' condition."""

    def __init__(self, loop_cpu):
        if not shutil.which("stress-ng"):
            fail("stress-ng is not installed (scripts/setup installs it)")
        others = [c for c in range(os.cpu_count()) if c != loop_cpu] or [loop_cpu]
        self.where = (f"CPU {','.join(map(str, others))}" if others != [loop_cpu]
                      else f"CPU {loop_cpu}, the loop's own (this machine has one CPU)")
        w = str(len(others))
        self.cmd = ["stress-ng", "--taskset", ",".join(map(str, others)), "--cpu", w, "--cpu-method", "matrixprod",
                    "--cache", w, "--vm", "1", "--vm-bytes", "256M", "--quiet"]
        self.p = None

    def __enter__(self):
        self.p = subprocess.Popen(self.cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)
        time.sleep(1.0)  # let the workers start
        if self.p.poll() is not None:
            fail(f"stress-ng exited at once (status {self.p.returncode}): {' '.join(self.cmd)}")
        return self

    def __exit__(self, *exc):
        try:
            os.killpg(self.p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        self.p.wait(timeout=30)


def run_ours(args, rate, cpu, load_name, workdir):
    tag = f"{int(rate)}hz-{load_name}"
    cfg = os.path.join(workdir, f"rig-{tag}.toml")
    rig_config(args.rig, rate, cpu, args.priority, f"/tensorhap-bench-latency-{os.getpid()}-{tag}", cfg)
    out = os.path.join(workdir, f"run-{tag}")
    cmd = [os.path.join(args.build_dir, "apps", "tensorhapd"), "--config", cfg, "--scene", args.scene,
           "--bank", args.bank, "--duration", str(args.seconds), "--out", out]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"tensorhapd exited {r.returncode} (2: a latched fault): {' '.join(cmd)}\n{r.stdout}{r.stderr}")
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    with open(os.path.join(out, "trace.csv")) as f:
        rows = list(csv.DictReader(f))
    if not rows or "wake_jitter_us" not in rows[0]:
        fail(f"{out}/trace.csv: empty or without a wake_jitter_us column (a tensorhapd older than this script?)")
    if len(rows) != summary["ticks"]:
        fail(f"{out}/trace.csv: {len(rows)} rows for {summary['ticks']} ticks (the trace lost ticks)")
    if not summary["realtime"]["fifo"]:
        print(f"  warning: tensorhapd ran without SCHED_FIFO ({tag}): run as root for real-time figures",
              file=sys.stderr)
    # A tick that wakes more than a period late serves the latest deadline and drops the ones it missed (counted in
    # skipped_deadlines), so wake_jitter_us (wake - the deadline served) never exceeds a period. cyclictest has no
    # such skip: to compare, a tick's latency is taken against its natural deadline, the one after the previous
    # tick's: wake_jitter + (deadlines skipped since the previous tick) x period.
    period_us = 1e6 / rate
    late, prev = [], 0
    for x in rows:
        sk = int(x["skipped_deadlines"])
        late.append(float(x["wake_jitter_us"]) + (sk - prev) * period_us)
        prev = sk
    return {"summary": summary, "cmd": " ".join(cmd), "wake": late,
            "jitter": [float(x["wake_jitter_us"]) for x in rows],
            "stages": {s: [float(x[f"{s}_us"]) for x in rows] for s in STAGES}}


def run_cyclictest(args, rate, cpu):
    if not shutil.which("cyclictest"):
        fail("cyclictest is not installed (scripts/setup installs rt-tests)")
    interval = int(round(1e6 / rate))
    loops = int(round(args.seconds * rate))
    cmd = ["cyclictest", "-m", f"-p{args.priority}", f"-i{interval}", f"-l{loops}", f"-a{cpu}", "-t1", "-q",
           f"-h{HIST_MAX_US}"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"cyclictest exited {r.returncode}: {' '.join(cmd)}\n{r.stderr}")
    hist, mn, mx, overflow = {}, None, None, 0
    for line in r.stdout.splitlines():
        m = re.match(r"# (Min|Max) Latencies:\s+(\d+)", line)
        if m:
            if m.group(1) == "Min":
                mn = int(m.group(2))
            else:
                mx = int(m.group(2))
        m = re.match(r"# Histogram Overflows:\s+(\d+)", line)
        if m:
            overflow = int(m.group(1))
        parts = line.split()
        if not line.startswith("#") and len(parts) == 2 and parts[0].isdigit() and int(parts[1]):
            hist[int(parts[0])] = int(parts[1])
    n = sum(hist.values()) + overflow
    if mn is None or mx is None or n == 0:
        fail(f"could not read cyclictest's histogram: {' '.join(cmd)}\n{r.stdout[-2000:]}")
    s = {"n": n, "min": float(mn), "max": float(mx)}
    for q, k in ((0.5, "p50"), (0.99, "p99"), (0.999, "p999")):
        s[k] = hist_percentile(hist, n, q)  # None: beyond the histogram, only "> HIST_MAX_US" is known
    return {"stats": s, "hist": hist, "overflow": overflow, "cmd": " ".join(cmd)}


def fmt(v):
    if v is None:
        return f"> {HIST_MAX_US / 1000:g} ms"
    if v >= 1000:
        return f"{v / 1000:.2f} ms"
    if v >= 100:
        return f"{v:.0f} µs"
    return f"{v:.1f} µs"


def ratio(a, b):
    return f"{a / b:.2f}" if (a is not None and b) else "–"


def plots(results, out, rates, loads):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def save(fig, name):
        tmp = os.path.join(out, ".tmp-" + name)
        fig.savefig(tmp, dpi=110, format="png")
        os.replace(tmp, os.path.join(out, name))
        plt.close(fig)

    for rate in rates:
        fig, axes = plt.subplots(1, len(loads), figsize=(6 * len(loads), 4), squeeze=False)
        for ax, load in zip(axes[0], loads):
            r = results[(rate, load)]
            top = int(min(HIST_MAX_US, max(100.0, percentile(sorted(r["ours"]["wake"]), 0.9999) * 1.2)))
            s = r["ours_stats"]
            ax.hist([min(x, top) for x in r["ours"]["wake"]], bins=range(0, top + 2), histtype="step",
                    color="tab:blue", label=f"tensorhapd (p50 {fmt(s['p50'])}, max {fmt(s['max'])})")
            if r["cyc"]:
                h, c = r["cyc"]["hist"], r["cyc"]["stats"]
                xs = list(range(0, top + 1))
                ys = [h.get(b, 0) for b in xs]
                ys[-1] += sum(v for b, v in h.items() if b > top) + r["cyc"]["overflow"]
                ax.step(xs, ys, where="post", color="tab:orange",
                        label=f"cyclictest (p50 {fmt(c['p50'])}, max {fmt(c['max'])})")
            ax.set_yscale("log")
            ax.set_xlabel(f"wake-up latency (µs, 1 µs bins; the last holds all ≥ {top} µs)")
            ax.set_ylabel("ticks")
            ax.set_title(f"{rate / 1000:g} kHz, {load}")
            ax.legend(fontsize=8)
        fig.tight_layout()
        save(fig, f"latency_{int(rate)}.png")
    fig, ax = plt.subplots(figsize=(10, 4))
    runs = [(rate, load) for rate in rates for load in loads]
    width = 0.8 / len(runs)
    for i, (rate, load) in enumerate(runs):
        st = results[(rate, load)]["stage_stats"]
        xs = [k + i * width for k in range(len(STAGES))]
        ax.bar(xs, [max(st[s]["p50"], 1e-3) for s in STAGES], width, label=f"{rate / 1000:g} kHz, {load}")
        ax.scatter(xs, [max(st[s]["p999"], 1e-3) for s in STAGES], marker="_", s=120, color="k")
    ax.set_xticks([k + 0.4 - width / 2 for k in range(len(STAGES))])
    ax.set_xticklabels(STAGES)
    ax.set_yscale("log")
    ax.set_ylabel("µs per tick (bars: p50, dashes: p99.9)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, "stages.png")


def main():
    ap = argparse.ArgumentParser(prog="tensorhap-bench latency", description=__doc__.split("\n")[0])
    ap.add_argument("--build-dir", default="build")
    ap.add_argument("--out", default=None, help="default <build-dir>/bench/latency")
    ap.add_argument("--rig", default="config/rigs/sim.toml")
    ap.add_argument("--scene", default="config/scenes/liver.toml")
    ap.add_argument("--bank", default=None, help="default <out>/<scene>.bank, built when missing or stale")
    ap.add_argument("--seconds", type=float, default=10.0, help="per run (default 10: the whole scripted session)")
    ap.add_argument("--rates", default="1000,4000")
    ap.add_argument("--loads", default="idle,stress", help="idle, stress or both (the default)")
    ap.add_argument("--cpu", type=int, default=None, help="the loop's CPU (default: the last one)")
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--no-cyclictest", action="store_true")
    args = ap.parse_args()
    try:
        rates = [float(x) for x in args.rates.split(",") if x]
    except ValueError:
        fail(f"--rates: not a comma-separated list of numbers: {args.rates}")
    loads = [x for x in args.loads.split(",") if x]
    for load in loads:
        if load not in ("idle", "stress"):
            fail(f"--loads: unknown load '{load}' (idle, stress)")
    if not rates or any(not (10 <= r <= 20000) for r in rates):
        fail(f"--rates: each rate must be in [10, 20000] Hz, got {args.rates}")
    if not loads:
        fail("--loads: nothing to run")
    if args.seconds <= 0:
        fail("--seconds must be positive")
    cpu = os.cpu_count() - 1 if args.cpu is None else args.cpu
    if not 0 <= cpu < os.cpu_count():
        fail(f"--cpu {cpu}: this machine has CPUs 0..{os.cpu_count() - 1}")
    for p in (args.rig, args.scene):
        if not os.path.isfile(p):
            fail(f"{p}: no such file")
    out = args.out or os.path.join(args.build_dir, "bench", "latency")
    work = os.path.join(out, "runs")
    os.makedirs(work, exist_ok=True)
    daemon = os.path.join(args.build_dir, "apps", "tensorhapd")
    if not os.access(daemon, os.X_OK):
        fail(f"{daemon}: not built (scripts/tensorhap-bench latency builds it)")
    if args.bank is None:
        args.bank = os.path.join(out, os.path.basename(args.scene).rsplit(".", 1)[0] + ".bank")
        chk = subprocess.run([daemon, "--config", args.rig, "--scene", args.scene, "--bank", args.bank,
                              "--check-config"], capture_output=True, text=True)
        if chk.returncode != 0:
            print(f"tensorhap-bench latency: building {args.bank}", flush=True)
            b = subprocess.run([os.path.join(args.build_dir, "offline", "tensorhap-build"), "build", args.scene, "-o",
                                args.bank], capture_output=True, text=True)
            if b.returncode != 0:
                fail(f"tensorhap-build build {args.scene} failed:\n{b.stdout}{b.stderr}")

    m = machine()
    root = os.geteuid() == 0
    if not root and not args.no_cyclictest:
        print("tensorhap-bench latency: not root: cyclictest cannot take SCHED_FIFO, so it is skipped", file=sys.stderr)
        args.no_cyclictest = True
    print(f"tensorhap-bench latency: {m['cpu']} x{m['cpus']}, kernel {m['kernel']} ({m['preemption']}), "
          f"{m['virtualization']}, governor {m['governor']}, load average {m['loadavg_start']}")
    print(f"  loop and cyclictest on CPU {cpu}, SCHED_FIFO {args.priority}, {args.seconds:g} s per run"
          f"{'' if root else ' (not root: SCHED_OTHER, the figures are not real-time ones)'}", flush=True)
    results, load_where = {}, ""
    for load in loads:
        ctx = Load(cpu) if load == "stress" else None
        if ctx:
            ctx.__enter__()
            load_where = ctx.where
            print(f"  load: {' '.join(ctx.cmd)}", flush=True)
        try:
            for rate in rates:
                ours = run_ours(args, rate, cpu, load, work)
                cyc = None if args.no_cyclictest else run_cyclictest(args, rate, cpu)
                r = {"ours": ours, "cyc": cyc, "ours_stats": summarize(ours["wake"]),
                     "jitter_stats": summarize(ours["jitter"]),
                     "stage_stats": {s: summarize(ours["stages"][s]) for s in STAGES}}
                results[(rate, load)] = r
                s, sm = r["ours_stats"], ours["summary"]
                print(f"  {rate / 1000:g} kHz {load:6s} tensorhapd wake p50 {fmt(s['p50'])}, p99.9 {fmt(s['p999'])}, "
                      f"max {fmt(s['max'])}; overruns {sm['overruns']}, skipped {sm['skipped_deadlines']}"
                      + (f"; cyclictest p50 {fmt(cyc['stats']['p50'])}, max {fmt(cyc['stats']['max'])}" if cyc
                         else ""), flush=True)
        finally:
            if ctx:
                ctx.__exit__(None, None, None)

    # ---- outputs
    cols = ["rate_hz", "load", "source", "metric", "n", "min", "p50", "p99", "p999", "max", "overruns", "skipped",
            "fifo"]
    rows, hist_rows = [], []
    for (rate, load), r in results.items():
        sm = r["ours"]["summary"]
        base = {"rate_hz": rate, "load": load, "source": "tensorhapd", "overruns": sm["overruns"],
                "skipped": sm["skipped_deadlines"], "fifo": sm["realtime"]["fifo"]}
        rows.append({**base, "metric": "wake_latency", **r["ours_stats"]})
        rows.append({**base, "metric": "wake_jitter_served_deadline", **r["jitter_stats"]})
        rows += [{**base, "metric": f"{st}_compute", **r["stage_stats"][st]} for st in STAGES]
        if r["cyc"]:
            c = r["cyc"]["stats"]
            rows.append({"rate_hz": rate, "load": load, "source": "cyclictest", "metric": "wake_latency",
                         "fifo": root, **{k: ("" if v is None else v) for k, v in c.items()}})
            hist_rows += [(rate, load, "cyclictest", b, n) for b, n in sorted(r["cyc"]["hist"].items())]
            if r["cyc"]["overflow"]:
                hist_rows.append((rate, load, "cyclictest", f">{HIST_MAX_US}", r["cyc"]["overflow"]))
        counts, over = {}, 0
        for x in r["ours"]["wake"]:
            if x > HIST_MAX_US:
                over += 1
            else:
                counts[int(x)] = counts.get(int(x), 0) + 1
        hist_rows += [(rate, load, "tensorhapd", b, n) for b, n in sorted(counts.items())]
        if over:
            hist_rows.append((rate, load, "tensorhapd", f">{HIST_MAX_US}", over))
    atomic_write(os.path.join(out, "latency.csv"),
                 "\n".join([",".join(cols)] + [",".join(str(row.get(c, "")) for c in cols) for row in rows]) + "\n")
    atomic_write(os.path.join(out, "histogram.csv"),
                 "rate_hz,load,source,bin_us,count\n" + "".join(",".join(map(str, h)) + "\n" for h in hist_rows))

    md = [f"Machine: {m['cpu']}, {m['cpus']} CPUs, {m['memory_GiB']} GiB; kernel {m['kernel']}, {m['preemption']}; "
          f"{m['virtualization']}; governor: {m['governor']}; isolated CPUs: {m['isolated_cpus']}; "
          f"load average at the start {m['loadavg_start'].split(' ')[0]}. Loop and cyclictest on CPU {cpu}, "
          f"SCHED_FIFO {args.priority}{'' if root else ' asked for but not granted (not root)'}, {args.seconds:g} s "
          f"per run" + (f"; the load: stress-ng on {load_where}." if load_where else "."), "",
          "Wake-up latency (wake − natural deadline: a tick more than a period late also counts the deadlines it "
          "skipped, as cyclictest does; p50 ratio in bold):", "",
          "| rate | load | source | min | p50 | p99 | p99.9 | max | overruns / skipped |",
          "|---|---|---|---|---|---|---|---|---|"]
    for (rate, load), r in results.items():
        s, sm = r["ours_stats"], r["ours"]["summary"]
        md.append(f"| {rate / 1000:g} kHz | {load} | tensorhapd | {fmt(s['min'])} | {fmt(s['p50'])} | "
                  f"{fmt(s['p99'])} | {fmt(s['p999'])} | {fmt(s['max'])} | {sm['overruns']} / "
                  f"{sm['skipped_deadlines']} of {sm['ticks']} ticks |")
        if r["cyc"]:
            c = r["cyc"]["stats"]
            md.append(f"| | | cyclictest | {fmt(c['min'])} | {fmt(c['p50'])} | {fmt(c['p99'])} | {fmt(c['p999'])} | "
                      f"{fmt(c['max'])} | – |")
            md.append(f"| | | **ratio** | {ratio(s['min'], c['min'])} | **{ratio(s['p50'], c['p50'])}** | "
                      f"{ratio(s['p99'], c['p99'])} | {ratio(s['p999'], c['p999'])} | {ratio(s['max'], c['max'])} | |")
    md += ["", "Compute per tick, by stage (tensorhapd's clock around each stage; total = the whole step):", "",
           "| rate | load | stage | min | p50 | p99 | p99.9 | max |", "|---|---|---|---|---|---|---|---|"]
    for (rate, load), r in results.items():
        for st in STAGES:
            s = r["stage_stats"][st]
            md.append(f"| {rate / 1000:g} kHz | {load} | {st} | {fmt(s['min'])} | {fmt(s['p50'])} | {fmt(s['p99'])} | "
                      f"{fmt(s['p999'])} | {fmt(s['max'])} |")
    atomic_write(os.path.join(out, "latency.md"), "\n".join(md) + "\n")
    js = {"machine": m, "cpu": cpu, "priority": args.priority, "seconds": args.seconds, "root": root,
          "load": load_where,
          "runs": [{"rate_hz": rate, "load": load, "tensorhapd": r["ours_stats"], "stages": r["stage_stats"],
                    "summary": r["ours"]["summary"], "tensorhapd_cmd": r["ours"]["cmd"],
                    "cyclictest": r["cyc"]["stats"] if r["cyc"] else None,
                    "cyclictest_cmd": r["cyc"]["cmd"] if r["cyc"] else None} for (rate, load), r in results.items()]}
    atomic_write(os.path.join(out, "latency.json"), json.dumps(js, indent=1) + "\n")
    plots(results, out, rates, loads)
    print("\n".join(md[2:]))
    print(f"tensorhap-bench latency: wrote {out}/: latency.csv, latency.json, latency.md, histogram.csv, "
          + ", ".join(f"latency_{int(r)}.png" for r in rates) + ", stages.png")


if __name__ == "__main__":
    main()
