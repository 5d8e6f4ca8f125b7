#!/usr/bin/python3
"""The speed vs accuracy sweep (`tensorhap-bench tradeoff`, issue 6): runs tensorhap-bench-tradeoff on

  * liver_fine (config/scenes/liver_fine.toml): bank threshold x precision, contact law, contact-set cap and tool
    radius, one at a time around the default point (threshold 1e-2, float32, frictionless, cap 32, 4 mm probe);
  * liver (config/scenes/liver.toml): the default point and its reference (a coarse mesh with other supports);
  * a gmsh block (tests/bench/tradeoff_block.geo, 0.3 x 0.3 x 0.15 m, bottom fixed) at >= 4 resolutions: the
    default point, its reference, the flat punch (a = 1 cm, d = 0.1 mm) against F = 2 a E d / (1 - nu^2), the
    probe's mean force against Hertz F = 4/3 E/(1 - nu^2) R^1/2 d^3/2, and the force error against the finest
    block's reference (threshold 0, float64, cap 64) on the same trajectory; one block (1.8 mm) also sweeps
    threshold x precision (where pruning shows on a broad contact: the punch);
  * the gmsh cantilever (tests/data/beam/cantilever.geo) at >= 4 resolutions: tip deflection against Timoshenko,
    at threshold 0 / float64 and at the default threshold / float32;

then merges the rows into one CSV and one JSON, draws the Pareto plots (error vs tick time, error vs bank memory,
the Pareto front marked) and the scaling plot (build time, bank size and tick time against nodes, candidates and
contact points, with least-squares exponents on log-log) and the Markdown tables docs/tradeoffs.md quotes
(tradeoff_tables.md), every file written to a temporary name then renamed. Raw per-scene CSV/JSON/logs and force
traces go to <out>/raw, the generated meshes and scenes to <out>/meshes.
It checks its own outputs (columns, finite values, JSON, PNG) and exits non-zero when one is missing or malformed.
Timings are reported, never judged.

  /usr/bin/python3 tests/bench/tradeoff.py [--build-dir build] [--out DIR] [--quick | --smoke]

--out defaults to <build-dir>/bench/tradeoff. --quick: a small grid (< 2 min); --smoke: a tiny one for ctest.
It does not build: build the target tensorhap-bench-tradeoff in the build directory first.
"""
import argparse
import csv
import io
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SRC = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BLOCK_GEO = os.path.join(SRC, "tests", "bench", "tradeoff_block.geo")
BEAM_GEO = os.path.join(SRC, "tests", "data", "beam", "cantilever.geo")

# Must match tests/data/beam/cantilever.geo and the scene written below.
BEAM = dict(L=1.0, b=0.1, t=0.1, E=1e6, nu=0.3, P=1.0)
# The block scene below: E, nu, the punch.
BLOCK = dict(E=3000.0, nu=0.45, a_mm=10.0, d_mm=0.1)

THRESHOLDS = "0,1e-4,1e-3,3e-3,1e-2,3e-2,1e-1"


def log(msg):
    print("tradeoff: " + msg, flush=True)


def timoshenko():
    b, t, L, E, nu, P = BEAM["b"], BEAM["t"], BEAM["L"], BEAM["E"], BEAM["nu"], BEAM["P"]
    area, inertia = b * t, b * t ** 3 / 12.0
    G = E / (2 * (1 + nu))
    kappa = 10 * (1 + nu) / (12 + 11 * nu)
    return P * L ** 3 / (3 * E * inertia) + P * L / (kappa * G * area)


def hertz(radius_m, depth_m):
    """Hertz: a rigid sphere of radius R pressed by d into an elastic half-space, F = 4/3 E/(1 - nu^2) R^1/2 d^3/2."""
    return 4.0 / 3.0 * BLOCK["E"] / (1 - BLOCK["nu"] ** 2) * math.sqrt(radius_m) * depth_m ** 1.5


def punch_analytic():
    a, d = 1e-3 * BLOCK["a_mm"], 1e-3 * BLOCK["d_mm"]
    return 2 * a * BLOCK["E"] * d / (1 - BLOCK["nu"] ** 2)


def write_atomic(path, text):
    tmp = os.path.join(os.path.dirname(path) or ".", "." + os.path.basename(path) + ".tmp.%d" % os.getpid())
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def save_fig(fig, path):
    tmp = os.path.join(os.path.dirname(path), "." + os.path.basename(path) + ".tmp.%d.png" % os.getpid())
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def gmsh(geo, h, out, extra=()):
    if os.path.exists(out) and os.path.getmtime(out) > os.path.getmtime(geo):
        return  # made from this geometry by an earlier run
    exe = shutil.which("gmsh")
    if not exe:
        sys.exit("tradeoff: gmsh is not on PATH (scripts/setup installs it, Debian package gmsh)")
    cmd = [exe, "-3", geo, "-setnumber", "h", repr(h), *extra, "-format", "msh22", "-o", out + ".tmp.msh", "-v", "0"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not os.path.exists(out + ".tmp.msh"):
        sys.exit("tradeoff: %s failed (status %d): %s" % (" ".join(cmd), r.returncode, (r.stdout + r.stderr)[-500:]))
    os.replace(out + ".tmp.msh", out)


def block_scene(msh, h):
    return (
        'name = "block_h%g"\n' % (1e3 * h)
        + '[mesh]\nfile = "%s"\nunit = "m"\n' % os.path.basename(msh)
        + "[material]\nyoungs_pa = %r\npoisson = %r\n" % (BLOCK["E"], BLOCK["nu"])
        + "[[fixed]]\nbox = { min = [-1.0, -1.0, -0.1501], max = [1.0, 1.0, -0.1499] }\n"
        + "[contact]\ntouchable = { sphere = { center = [0.0, 0.0, 0.0], radius = 0.016 } }\n"
        + '[storage]\nnodes = "surface"\nthreshold = 1e-2\nprecision = "float32"\n'
        + "[check]\nsamples = 0\n"
    )


def beam_scene(msh, h):
    return (
        'name = "cantilever_h%g"\n' % (1e3 * h)
        + '[mesh]\nfile = "%s"\nunit = "m"\n' % os.path.basename(msh)
        + "[material]\nyoungs_pa = %r\npoisson = %r\n" % (BEAM["E"], BEAM["nu"])
        + '[[fixed]]\ntag = "clamp"\n[contact]\ntouchable = { tag = "tip" }\n'
        + '[storage]\nthreshold = 0.0\nprecision = "float64"\n[check]\nsamples = 0\n'
    )


def grids(mode):
    """What each mode runs. Every list of mesh sizes is decreasing (the last is the finest)."""
    if mode == "smoke":
        return dict(
            fine=None,
            liver=dict(thresholds="0,1e-2", precisions="float32,float64", laws="sticky", caps="8", radii="2",
                       ticks=100, warmup=10),
            block_h=[0.015, 0.012],
            beam_h=[0.05, 0.04],
            ticks=100, warmup=10, beam_thresholds="0", block_thresholds="", block_sweep_h=None)
    if mode == "quick":
        return dict(
            fine=dict(thresholds="0,1e-3,1e-2,1e-1", precisions="float32,float64", laws="sticky,frictionless,coulomb",
                      caps="8,16,64", radii="2,4,8", ticks=1500, warmup=200),
            liver=dict(thresholds="", precisions="", laws="", caps="", radii="", ticks=1500, warmup=200),
            block_h=[0.006, 0.0042, 0.003, 0.0021],
            beam_h=[0.05, 0.0333, 0.025, 0.0167],
            ticks=1500, warmup=200, beam_thresholds="0,1e-2", block_thresholds="0,1e-2,1e-1", block_sweep_h=0.0021)
    return dict(
        fine=dict(thresholds=THRESHOLDS, precisions="float32,float64", laws="sticky,frictionless,coulomb",
                  caps="4,8,16,32,64", radii="2,3,4,6,8", ticks=5000, warmup=500),
        liver=dict(thresholds="0,1e-3,1e-2,1e-1", precisions="float32,float64", laws="", caps="", radii="",
                   ticks=5000, warmup=500),
        block_h=[0.005, 0.0035, 0.0025, 0.0018, 0.00125, 0.001],
        beam_h=[0.05, 0.0333, 0.025, 0.0167, 0.0125],
        ticks=5000, warmup=500, beam_thresholds="0,1e-3,1e-2,1e-1", block_thresholds=THRESHOLDS, block_sweep_h=0.0018)


REPLOT = False


def run_bench(exe, args, raw_dir, label):
    csv_path = os.path.join(raw_dir, label + ".csv")
    json_path = os.path.join(raw_dir, label + ".json")
    cmd = [exe, "--label", label, "--csv", csv_path, "--json", json_path, *args]
    t0 = time.time()
    if REPLOT:  # the raw outputs of an earlier run of the same mode
        if not os.path.exists(csv_path):
            sys.exit("tradeoff: --replot: %s is missing: run without --replot first" % csv_path)
    else:
        r = subprocess.run(cmd, capture_output=True, text=True)
        with open(os.path.join(raw_dir, label + ".log"), "w") as f:
            f.write(" ".join(cmd) + "\n" + r.stdout + r.stderr)
        if r.returncode != 0:
            sys.exit("tradeoff: %s failed (status %d):\n%s" % (" ".join(cmd), r.returncode,
                                                               (r.stdout + r.stderr)[-2000:]))
        log("%-22s %5.1f s" % (label, time.time() - t0))
    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    for i, r in enumerate(rows):  # a row with too many or too few fields is malformed
        if None in r or None in r.values():
            sys.exit("tradeoff: %s line %d: %d fields, the header has %d" % (csv_path, i + 2, len(
                [v for k, v in r.items() if k is not None]) + len(r.get(None, [])), len(r) - (None in r)))
    if not rows:
        sys.exit("tradeoff: %s has no rows" % csv_path)
    with open(json_path) as f:
        meta = json.load(f)
    return rows, meta, " ".join(os.path.relpath(c, SRC) if os.path.isabs(c) and c.startswith(SRC) else c for c in cmd)


def fnum(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def read_trace(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return np.array([[fnum(r["fx_N"]), fnum(r["fy_N"]), fnum(r["fz_N"])] for r in rows])


def trace_name(label, r):
    return "%s_t%g_%s_%s_c%d_r%g.csv" % (label, fnum(r["threshold"]), r["precision"], r["law"], int(r["cap"]),
                                         fnum(r["radius_mm"]))


def force_errors(got, ref):
    n = min(len(got), len(ref))
    d = np.linalg.norm(got[:n] - ref[:n], axis=1)
    peak = np.max(np.linalg.norm(ref[:n], axis=1))
    return float(np.max(d) / peak), float(np.sqrt(np.mean(d ** 2)) / peak)


def fit(xs, ys):
    """Least-squares exponent and prefactor of y = c x^p on log-log, over finite positive pairs."""
    pts = [(x, y) for x, y in zip(xs, ys) if x > 0 and y > 0 and math.isfinite(x) and math.isfinite(y)]
    if len(pts) < 2:
        return None
    lx = np.log([p[0] for p in pts])
    ly = np.log([p[1] for p in pts])
    p, c = np.polyfit(lx, ly, 1)
    resid = ly - (p * lx + c)
    return dict(exponent=float(p), prefactor=float(math.exp(c)), points=len(pts),
                rms_log_residual=float(np.sqrt(np.mean(resid ** 2))))


def pareto(points):
    """Indices of the points no other point beats in both coordinates (smaller is better in both)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], float("inf")
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def pct(v, digits=3):
    x = fnum(v)
    if not math.isfinite(x):
        return "–"
    if x == 0:
        return "0"
    return ("%." + str(digits) + "g%%") % (100 * x)


def us(v):
    x = fnum(v)
    return "–" if not math.isfinite(x) else "%.1f" % (1e-3 * x) if x < 1e5 else "%.0f" % (1e-3 * x)


def mib(v):
    return "%.2f" % (fnum(v) / 2 ** 20)


def tables_md(rows, fits, summary):
    """The figures docs/tradeoffs.md quotes, one Markdown table per sweep."""
    o = []
    m = summary["machine"]
    o.append("Generated by `tests/bench/tradeoff.py` (%s mode) at %s on %s, %s CPUs, %s; load average %s at "
             "start, %s at end; %s s.\n" % (summary["mode"], summary["when_utc"], m.get("cpu"), m.get("nproc"),
                                            m.get("kernel"), m.get("loadavg_start"), m.get("loadavg_end"),
                                            summary["wall_s"]))
    fine = [r for r in rows if r["family"] == "liver_fine"]
    if fine:
        o.append("### liver_fine: threshold x precision (frictionless, cap 32, 4 mm probe pressed 1 mm)\n")
        o.append("| threshold | precision | bank MiB | blocks | build s | force err max | disp err max | disp err RMS "
                 "| tick p50 µs | p99 µs | p99.9 µs |")
        o.append("|---|---|---|---|---|---|---|---|---|---|---|")
        sel = [r for r in fine if r["axis"] in ("threshold_precision", "default") or (
            r["axis"] == "reference" and r["law"] == "frictionless" and r["radius_mm"] == "4")]
        sel.sort(key=lambda r: (fnum(r["threshold"]), r["precision"], int(r["cap"])))
        for r in sel:
            o.append("| %s%s | %s%s | %s | %s | %.2f | %s | %s | %s | %s | %s | %s |" % (
                r["threshold"], " (default)" if r["axis"] == "default" else "", r["precision"],
                ", cap 64 (reference)" if r["axis"] == "reference" else "", mib(r["bank_bytes"]), r["blocks"],
                fnum(r["build_s"]), pct(r["force_err_max"]), pct(r["disp_err_max"]), pct(r["disp_err_rms"]),
                us(r["tick_p50_ns"]), us(r["tick_p99_ns"]), us(r["tick_p999_ns"])))
        o.append("\n### liver_fine: contact law, contact-set cap, tool radius (threshold 1e-2, float32 unless named)\n")
        o.append("| axis | law | cap | tool radius mm | contact points mean (max) | ticks at the cap | force err max "
                 "| disp err RMS | tick p50 µs | p99 µs | p99.9 µs | reference (same law, tool) p50 / p99.9 µs |")
        o.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
        refs = {(r["law"], r["radius_mm"]): r for r in fine if r["axis"] == "reference"}
        for axis in ("law", "cap", "radius", "default"):
            for r in [r for r in fine if r["axis"] == axis]:
                ref = refs.get((r["law"], r["radius_mm"]))
                o.append("| %s | %s | %s | %s | %.1f (%s) | %s | %s | %s | %s | %s | %s | %s |" % (
                    axis, r["law"], r["cap"], r["radius_mm"], fnum(r["points_mean"]), r["points_max"], r["cap_ticks"],
                    pct(r["force_err_max"]), pct(r["disp_err_rms"]), us(r["tick_p50_ns"]), us(r["tick_p99_ns"]),
                    us(r["tick_p999_ns"]),
                    "%s / %s" % (us(ref["tick_p50_ns"]), us(ref["tick_p999_ns"])) if ref else "–"))
    liver = [r for r in rows if r["family"] == "liver"]
    if liver:
        o.append("\n### liver (181 nodes, hung from three nodes)\n")
        o.append("| axis | threshold | precision | law | cap | tool radius mm | bank MiB | blocks | build s | "
                 "force err max | disp err RMS | tick p50 µs | p99.9 µs |")
        o.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in sorted(liver, key=lambda r: (fnum(r["threshold"]), r["precision"], int(r["cap"]))):
            o.append("| %s | %s | %s | %s | %s | %s | %s | %s | %.3f | %s | %s | %s | %s |" % (
                r["axis"], r["threshold"], r["precision"], r["law"], r["cap"], r["radius_mm"], mib(r["bank_bytes"]),
                r["blocks"],
                fnum(r["build_s"]), pct(r["force_err_max"]), pct(r["disp_err_rms"]), us(r["tick_p50_ns"]),
                us(r["tick_p999_ns"])))
    blk = [r for r in rows if r["family"] == "block" and r["axis"] in ("default", "reference")]
    if blk:
        o.append("\n### gmsh block: mesh resolution (4 mm probe pressed 1 mm, frictionless; flat punch a = %g mm, "
                 "d = %g mm)\n" % (BLOCK["a_mm"], BLOCK["d_mm"]))
        o.append("Default = threshold 1e-2, float32, cap 32; reference = threshold 0, float64, cap 64. Hertz "
                 "F = %.4g N; punch 2aEd/(1−ν²) = %.4g N.\n" % (fnum(blk[0]["hertz_N"]), punch_analytic()))
        o.append("| h mm | nodes | tets | candidates | config | bank MiB | build s | contact points | tick p50 µs | "
                 "p99.9 µs | force vs finest reference (max) | mean force vs Hertz | punch nodes | punch F vs "
                 "2aEd/(1−ν²) | bonded punch F |")
        o.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in blk:
            o.append("| %g | %s | %s | %s | %s | %s | %.3f | %.2f | %s | %s | %s | %s | %s | %s | %.4g N |" % (
                1e3 * fnum(r["level"]), r["nodes"], r["tets"], r["candidates"], r["axis"], mib(r["bank_bytes"]),
                fnum(r["build_s"]), fnum(r["points_mean"]), us(r["tick_p50_ns"]), us(r["tick_p999_ns"]),
                pct(r["force_err_max_vs_finest"]), "%+.1f%%" % (100 * fnum(r["hertz_err"])), r["punch_nodes"],
                "%+.1f%%" % (100 * fnum(r["punch_err"])), fnum(r["punch_bonded_N"])))
        swept = {r["label"] for r in rows if r["family"] == "block" and r["axis"] == "threshold_precision"}
        thr = [r for r in rows if r["label"] in swept and r["axis"] in ("threshold_precision", "default")]
        if thr:
            o.append("\n### block h = %g mm: threshold x precision on a broad contact (the punch, %s nodes)\n" % (
                1e3 * fnum(thr[0]["level"]), thr[0]["punch_nodes"]))
            o.append("| threshold | precision | bank MiB | blocks | punch F (N) | vs 2aEd/(1−ν²) | probe force err max "
                     "| disp err RMS |")
            o.append("|---|---|---|---|---|---|---|---|")
            for r in sorted(thr, key=lambda r: (fnum(r["threshold"]), r["precision"])):
                o.append("| %s | %s | %s | %s | %.5g | %+.2f%% | %s | %s |" % (
                    r["threshold"], r["precision"], mib(r["bank_bytes"]), r["blocks"],
                    fnum(r["punch_frictionless_N"]), 100 * fnum(r["punch_err"]), pct(r["force_err_max"]),
                    pct(r["disp_err_rms"])))
    beam = [r for r in rows if r["family"] == "cantilever"]
    if beam:
        o.append("\n### gmsh cantilever: tip deflection vs Timoshenko δ = %.5g m\n" % timoshenko())
        o.append("| h mm | nodes | tets | tip nodes | threshold | precision | bank MiB | build s | δ (m) | vs Timoshenko |")
        o.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in sorted(beam, key=lambda r: (-fnum(r["level"]), fnum(r["threshold"]), r["precision"])):
            if r["axis"] == "reference":
                continue  # the same bank as threshold 0 / float64
            o.append("| %.1f | %s | %s | %s | %s | %s | %s | %.3f | %.5e | %+.2f%% |" % (
                1e3 * fnum(r["level"]), r["nodes"], r["tets"], r["tip_nodes"], r["threshold"], r["precision"],
                mib(r["bank_bytes"]), fnum(r["build_s"]), fnum(r["tip_deflection_m"]), 100 * fnum(r["tip_err"])))
    o.append("\n### Scaling: least-squares exponents p of y = c x^p on log-log\n")
    o.append("| fit | p | points | RMS log residual |")
    o.append("|---|---|---|---|")
    for k, v in fits.items():
        if v:
            o.append("| %s | %.2f%s | %d | %.3f |" % (
                k, v["exponent"], " (nodes), %.2f (points)" % v["exponent_points"] if "exponent_points" in v else "",
                v["points"], v["rms_log_residual"]))
    return "\n".join(o) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build-dir", default="build", help="where tensorhap-bench-tradeoff was built (default build)")
    ap.add_argument("--out", default=None, help="output directory (default <build-dir>/bench/tradeoff)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="a small grid (< 2 min)")
    g.add_argument("--smoke", action="store_true", help="a tiny grid that only proves the pipeline (ctest)")
    ap.add_argument("--replot", action="store_true",
                    help="do not run: redo the merged CSV/JSON, tables and plots from <out>/raw of an earlier run")
    args = ap.parse_args()
    global REPLOT
    REPLOT = args.replot
    mode = "smoke" if args.smoke else "quick" if args.quick else "full"
    build = args.build_dir if os.path.isabs(args.build_dir) else os.path.join(os.getcwd(), args.build_dir)
    out = os.path.abspath(args.out or os.path.join(build, "bench", "tradeoff"))
    exe = os.path.join(build, "tests", "bench", "tensorhap-bench-tradeoff")
    if not os.access(exe, os.X_OK):
        sys.exit("tradeoff: %s not found: build it first (cmake --build %s --target tensorhap-bench-tradeoff)"
                 % (exe, args.build_dir))
    raw = os.path.join(out, "raw")
    traces = os.path.join(raw, "traces")
    meshes = os.path.join(out, "meshes")
    for d in (out, raw, traces, meshes):
        os.makedirs(d, exist_ok=True)
    G = grids(mode)
    t_start = time.time()
    load_start = open("/proc/loadavg").read().split()[:3]
    log("mode %s, output %s, load average %s" % (mode, out, " ".join(load_start)))
    all_rows, commands, metas = [], [], []

    def common(d):
        return ["--thresholds", d["thresholds"], "--precisions", d["precisions"], "--laws", d["laws"],
                "--caps", d["caps"], "--radii-mm", d["radii"], "--ticks", str(d["ticks"]), "--warmup", str(d["warmup"])]

    def take(rows, meta, cmd, family, level=None):
        for r in rows:
            r["family"] = family
            r["level"] = "" if level is None else repr(level)
        all_rows.extend(rows)
        metas.append(meta)
        commands.append(cmd)

    # 1. liver_fine: every axis.
    if G["fine"]:
        rows, meta, cmd = run_bench(exe, ["--scene", os.path.join(SRC, "config/scenes/liver_fine.toml"),
                                          *common(G["fine"]), "--trace-dir", traces], raw, "liver_fine")
        take(rows, meta, cmd, "liver_fine")
    # 2. liver (181 nodes).
    rows, meta, cmd = run_bench(exe, ["--scene", os.path.join(SRC, "config/scenes/liver.toml"), *common(G["liver"]),
                                      "--trace-dir", traces], raw, "liver")
    take(rows, meta, cmd, "liver")
    # 3. gmsh blocks: mesh resolution, flat punch, scaling.
    block_labels = []
    for li, h in enumerate(G["block_h"]):
        # One block also sweeps threshold x precision: a broad contact (the punch) is where pruning shows.
        thr = G["block_thresholds"] if h == G["block_sweep_h"] else ""
        msh = os.path.join(meshes, "block_h%g.msh" % (1e3 * h))
        if not REPLOT:
            gmsh(BLOCK_GEO, h, msh)
        scene = os.path.join(meshes, "block_h%g.toml" % (1e3 * h))
        write_atomic(scene, block_scene(msh, h))
        label = "block_h%g" % (1e3 * h)
        rows, meta, cmd = run_bench(exe, ["--scene", scene, "--thresholds", thr, "--precisions",
                                          "float32,float64" if thr else "", "--laws", "",
                                          "--caps", "", "--radii-mm", "", "--path-center", "0,0",
                                          "--ticks", str(G["ticks"]), "--warmup", str(G["warmup"]),
                                          "--punch-radius-mm", repr(BLOCK["a_mm"]), "--punch-depth-mm",
                                          repr(BLOCK["d_mm"]), "--trace-dir", traces], raw, label)
        take(rows, meta, cmd, "block", h)
        block_labels.append(label)
    # 4. gmsh cantilevers: Timoshenko.
    for h in G["beam_h"]:
        msh = os.path.join(meshes, "beam_h%g.msh" % (1e3 * h))
        if not REPLOT:
            gmsh(BEAM_GEO, h, msh)
        scene = os.path.join(meshes, "beam_h%g.toml" % (1e3 * h))
        write_atomic(scene, beam_scene(msh, h))
        label = "cantilever_h%g" % (1e3 * h)
        rows, meta, cmd = run_bench(exe, ["--scene", scene, "--thresholds", G["beam_thresholds"], "--precisions",
                                          "float32,float64", "--laws", "", "--caps", "", "--radii-mm", "",
                                          "--no-probe", "--tip-tag", "tip", "--tip-load-N", repr(BEAM["P"])], raw,
                                    label)
        take(rows, meta, cmd, "cantilever", h)

    # ---- derived columns
    delta_t = timoshenko()
    f_punch = punch_analytic()
    finest = block_labels[-1]
    ref_finest = None
    for r in all_rows:
        if r["label"] == finest and r["axis"] == "reference":
            ref_finest = read_trace(os.path.join(traces, trace_name(finest, r)))
    for r in all_rows:
        r["error_basis"] = "same mesh, threshold 0, float64, cap 64"
        r["force_err_max_vs_finest"] = r["force_err_rms_vs_finest"] = ""
        r["punch_analytic_N"] = r["punch_err"] = r["timoshenko_m"] = r["tip_err"] = ""
        r["force_mean_N"] = r["hertz_N"] = r["hertz_err"] = ""
        if r["family"] == "block":
            got = read_trace(os.path.join(traces, trace_name(r["label"], r)))
            # The sliding part of the trajectory (after the 100-tick press): mean |F| against Hertz.
            fmean = float(np.mean(np.linalg.norm(got[100:], axis=1)))
            fh = hertz(1e-3 * fnum(r["radius_mm"]), 1e-3 * fnum(r["depth_mm"]))
            r["force_mean_N"], r["hertz_N"], r["hertz_err"] = "%.6g" % fmean, "%.6g" % fh, "%.6g" % (fmean / fh - 1)
            emax, erms = force_errors(got, ref_finest)
            r["force_err_max_vs_finest"], r["force_err_rms_vs_finest"] = "%.6g" % emax, "%.6g" % erms
            r["punch_analytic_N"] = "%.6g" % f_punch
            r["punch_err"] = "%.6g" % (fnum(r["punch_frictionless_N"]) / f_punch - 1)
        if r["family"] == "cantilever":
            r["timoshenko_m"] = "%.6g" % delta_t
            r["tip_err"] = "%.6g" % (fnum(r["tip_deflection_m"]) / delta_t - 1)
        # The error the plots use: against the most accurate configuration available for that scene.
        r["error"] = r["force_err_max_vs_finest"] if r["family"] == "block" else r["force_err_max"]

    cols = list(all_rows[0].keys())
    for r in all_rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in all_rows:
        w.writerow({k: r.get(k, "") for k in cols})
    csv_path = os.path.join(out, "tradeoff.csv")
    write_atomic(csv_path, buf.getvalue())

    # ---- scaling: the block series (default point) against nodes and candidates; tick time against contact points
    blk = [r for r in all_rows if r["family"] == "block" and r["axis"] == "default"]
    blk_ref = [r for r in all_rows if r["family"] == "block" and r["axis"] == "reference"]
    contact = [r for r in all_rows if r["family"] == "liver_fine" and r["axis"] in ("radius", "default")
               and fnum(r["tick_p50_ns"]) > 0]
    col = lambda rows, k: [fnum(r[k]) for r in rows]  # noqa: E731
    fits = {
        "build_s_vs_nodes": fit(col(blk, "nodes"), col(blk, "build_s")),
        "build_s_vs_nodes_threshold0": fit(col(blk_ref, "nodes"), col(blk_ref, "build_s")),
        "bank_bytes_vs_nodes": fit(col(blk, "nodes"), col(blk, "bank_bytes")),
        "bank_bytes_vs_candidates": fit(col(blk, "candidates"), col(blk, "bank_bytes")),
        "bank_bytes_vs_candidates_threshold0": fit(col(blk_ref, "candidates"), col(blk_ref, "bank_bytes")),
        "candidates_vs_nodes": fit(col(blk, "nodes"), col(blk, "candidates")),
        "tick_p50_vs_nodes": fit(col(blk, "nodes"), col(blk, "tick_p50_ns")),
        "tick_p999_vs_nodes": fit(col(blk, "nodes"), col(blk, "tick_p999_ns")),
        "tick_p50_vs_contact_points": fit(col(contact, "timed_points_mean"), col(contact, "tick_p50_ns")),
        "tick_p999_vs_contact_points": fit(col(contact, "timed_points_mean"), col(contact, "tick_p999_ns")),
        "hertz_err_vs_h": fit([fnum(r["level"]) for r in blk_ref], [abs(fnum(r["hertz_err"])) for r in blk_ref]),
        "punch_err_vs_h": fit([h for h in (fnum(r["level"]) for r in blk_ref)],
                              [abs(fnum(r["punch_err"])) for r in blk_ref]),
    }
    # Per-tick time against mesh size and contact points together (the block series raises both at once):
    # log t = a log nodes + b log points + c over the block's default rows and liver_fine's tool-radius rows.
    both = [r for r in blk + contact if fnum(r["tick_p50_ns"]) > 0 and fnum(r["timed_points_mean"]) > 0]
    if len(both) >= 4:
        A = np.array([[math.log(fnum(r["nodes"])), math.log(fnum(r["timed_points_mean"])), 1.0] for r in both])
        for q in ("p50", "p999"):
            y = np.array([math.log(fnum(r["tick_%s_ns" % q])) for r in both])
            coef, *_ = np.linalg.lstsq(A, y, rcond=None)
            resid = y - A @ coef
            fits["tick_%s_vs_nodes_and_points" % q] = dict(
                exponent=float(coef[0]), exponent_points=float(coef[1]), prefactor=float(math.exp(coef[2])),
                points=len(both), rms_log_residual=float(np.sqrt(np.mean(resid ** 2))))
    beam_ref = [r for r in all_rows if r["family"] == "cantilever" and r["axis"] == "reference"]
    fits["tip_err_vs_h"] = fit([fnum(r["level"]) for r in beam_ref], [abs(fnum(r["tip_err"])) for r in beam_ref])

    # ---- plots. A Pareto front only means something within one scene and one error basis: the liver_fine sweep
    # (force and displacement error against its own reference) and the block's mesh series (force against Hertz).
    pngs = {}
    colors = {"default": "k", "reference": "tab:gray", "threshold_precision": "tab:blue", "law": "tab:red",
              "cap": "tab:green", "radius": "tab:purple"}
    floor = 1e-9
    fine_rows = [r for r in all_rows if r["family"] == "liver_fine" and fnum(r["tick_p50_ns"]) > 0]
    if not fine_rows:  # --smoke has no liver_fine: the small liver stands in
        fine_rows = [r for r in all_rows if r["family"] == "liver" and fnum(r["tick_p50_ns"]) > 0]
    fine_name = fine_rows[0]["label"]
    for r in all_rows:
        r["hertz_abs_err"] = "%.6g" % abs(fnum(r["hertz_err"])) if r["hertz_err"] else ""
    blk_rows = [r for r in all_rows if r["family"] == "block" and r["axis"] in ("default", "reference")]
    for r in blk_rows:
        r["hertz_abs_err"] = "%.6g" % abs(fnum(r["hertz_err"]))
    panels = (
        (fine_rows, "force_err_max", "%s: rendered force error, max over the trajectory / peak force\n(against "
         "threshold 0, float64, cap 64, same law and tool; %g = exact)" % (fine_name, floor)),
        (fine_rows, "disp_err_rms", "%s: displacement error, RMS over the moving nodes / push\n(same reference; "
         "%g = exact)" % (fine_name, floor)),
        (blk_rows, "hertz_abs_err", "gmsh block, 4 mm probe pressed 1 mm: |mean force / Hertz - 1|\n(labels: fine "
         "mesh size h in mm)"),
    )

    def label_of(r):
        if r["family"] == "block":
            return "h%g %s" % (1e3 * fnum(r["level"]), "ref" if r["axis"] == "reference" else "default")
        return "t%s %s %s c%s r%s" % (r["threshold"], r["precision"][5:], r["law"][:5], r["cap"], r["radius_mm"])

    for key, xk, xlabel, scale in (("time", "tick_p50_ns", "per-tick time, median (us)", 1e-3),
                                   ("memory", "bank_bytes", "bank size (MiB)", 1.0 / 2 ** 20)):
        fig, axes = plt.subplots(1, 3, figsize=(19, 6.2))
        for ax, (rows_p, ek, elabel) in zip(axes, panels):
            rows_p = [r for r in rows_p if math.isfinite(fnum(r.get(ek))) and fnum(r[xk]) > 0]
            pts = [(fnum(r[xk]) * scale, max(fnum(r[ek]), floor)) for r in rows_p]
            for axis, c in colors.items():
                sel = [i for i, r in enumerate(rows_p) if r["axis"] == axis]
                if sel:
                    ax.scatter([pts[i][0] for i in sel], [pts[i][1] for i in sel], c=c, s=36, alpha=0.8,
                               label=axis.replace("_", " x "))
            if key == "time":
                for i, r in enumerate(rows_p):  # the p99.9 as a thin bar to the right of the median
                    ax.plot([pts[i][0], fnum(r["tick_p999_ns"]) * scale], [pts[i][1]] * 2, c="0.8", lw=0.8,
                            zorder=0)
            if pts:
                front = pareto(pts)
                fp = sorted((pts[i] for i in front))
                ax.step([p[0] for p in fp], [p[1] for p in fp], where="post", c="tab:orange", lw=1.5,
                        label="Pareto front")
                ax.scatter([p[0] for p in fp], [p[1] for p in fp], facecolors="none", edgecolors="tab:orange",
                           s=110, lw=1.5)
                for i in (range(len(rows_p)) if rows_p is blk_rows or ek == "hertz_abs_err" else front):
                    ax.annotate(label_of(rows_p[i]), pts[i], fontsize=6, xytext=(4, 2), textcoords="offset points")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(xlabel + (" (grey bar: to p99.9)" if key == "time" else ""))
            ax.set_ylabel(elabel, fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6, loc="best")
        fig.suptitle("tensorhap speed vs accuracy (%s): error vs %s; orange: Pareto front (labels: threshold, "
                     "precision, law, cap, tool radius mm)" % (mode, key))
        fig.tight_layout()
        pngs[key] = os.path.join(out, "tradeoff_pareto_%s.png" % key)
        save_fig(fig, pngs[key])

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.8))

    def series(ax, xs, ys, label, fkey, m):
        ok = [(x, y) for x, y in zip(xs, ys) if x > 0 and y > 0]
        if not ok:
            return
        ax.loglog([p[0] for p in ok], [p[1] for p in ok], m, label=label + (
            " (p = %.2f)" % fits[fkey]["exponent"] if fits.get(fkey) else ""))

    n_blk = col(blk, "nodes")
    series(axs[0], n_blk, col(blk, "build_s"), "build time, s (threshold 1e-2)", "build_s_vs_nodes", "o-")
    series(axs[0], col(blk_ref, "nodes"), col(blk_ref, "build_s"), "build time, s (threshold 0)",
           "build_s_vs_nodes_threshold0", "o--")
    series(axs[0], n_blk, [1e-6 * x for x in col(blk, "tick_p50_ns")], "tick p50, ms", "tick_p50_vs_nodes", "s-")
    series(axs[0], n_blk, [1e-6 * x for x in col(blk, "tick_p999_ns")], "tick p99.9, ms", "tick_p999_vs_nodes", "s:")
    pts_blk = col(blk, "timed_points_mean")
    axs[0].set_xlabel("mesh nodes (gmsh block; contact points per tick %.1f .. %.1f: they grow with the mesh)" % (
        min(pts_blk, default=0), max(pts_blk, default=0)), fontsize=8)
    axs[0].set_title("time vs nodes")
    series(axs[1], col(blk, "candidates"), [x / 2 ** 20 for x in col(blk, "bank_bytes")],
           "bank MiB (1e-2, float32)", "bank_bytes_vs_candidates", "o-")
    series(axs[1], col(blk_ref, "candidates"), [x / 2 ** 20 for x in col(blk_ref, "bank_bytes")],
           "bank MiB (0, float64)", "bank_bytes_vs_candidates_threshold0", "o--")
    axs[1].set_xlabel("contact candidates (gmsh block)")
    axs[1].set_title("bank size vs candidates")
    series(axs[2], col(contact, "timed_points_mean"), [1e-3 * x for x in col(contact, "tick_p50_ns")],
           "tick p50, us", "tick_p50_vs_contact_points", "o")
    series(axs[2], col(contact, "timed_points_mean"), [1e-3 * x for x in col(contact, "tick_p999_ns")],
           "tick p99.9, us", "tick_p999_vs_contact_points", "s")
    axs[2].set_xlabel("contact points per tick (liver_fine, tool radius 2..8 mm)")
    axs[2].set_title("tick time vs contact points")
    for ax in axs:
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("tensorhap scaling (%s); p: least-squares exponent on log-log" % mode)
    fig.tight_layout()
    pngs["scaling"] = os.path.join(out, "tradeoff_scaling.png")
    save_fig(fig, pngs["scaling"])

    # ---- JSON. The load the benchmark ran under is the raw runs' (first start, last end); --replot keeps the
    # run's own time stamps from the tradeoff.json it replaces.
    when, wall = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), round(time.time() - t_start, 1)
    if REPLOT:
        try:
            with open(os.path.join(out, "tradeoff.json")) as f:
                old = json.load(f)
            when, wall = old["when_utc"], old["wall_s"]
        except (OSError, ValueError, KeyError):
            when, wall = metas[-1].get("when_utc", when), None
    summary = {
        "benchmark": "tradeoff",
        "mode": mode,
        "when_utc": when,
        "wall_s": wall,
        "machine": dict(metas[0]["machine"], python=platform.python_version(),
                        loadavg_start=metas[0]["machine"].get("loadavg_start"),
                        loadavg_end=metas[-1]["machine"].get("loadavg_end")),
        "references": {"timoshenko_m": delta_t, "punch_analytic_N": f_punch, "beam": BEAM, "block": BLOCK,
                       "finest_block": finest},
        "fits": fits,
        "commands": commands,
        "csv": csv_path,
        "plots": pngs,
        "rows": all_rows,
    }
    json_path = os.path.join(out, "tradeoff.json")
    write_atomic(json_path, json.dumps(summary, indent=1) + "\n")

    # ---- the tables docs/tradeoffs.md quotes, as Markdown
    md_path = os.path.join(out, "tradeoff_tables.md")
    write_atomic(md_path, tables_md(all_rows, fits, summary))

    # ---- self-check of the outputs
    problems = []
    with open(csv_path) as f:
        back = list(csv.DictReader(f))
    if len(back) != len(all_rows) or not back:
        problems.append("tradeoff.csv has %d rows, expected %d" % (len(back), len(all_rows)))
    for i, r in enumerate(back):
        for k in ("nodes", "bank_bytes", "blocks", "build_s"):
            if not fnum(r.get(k)) > 0:
                problems.append("tradeoff.csv row %d (%s %s): %s = '%s'" % (i + 2, r["label"], r["axis"], k, r.get(k)))
        if r["family"] != "cantilever":
            for k in ("force_err_max", "disp_err_max", "tick_p50_ns", "tick_p999_ns"):
                if not math.isfinite(fnum(r.get(k))):
                    problems.append("tradeoff.csv row %d (%s %s): %s = '%s'" % (i + 2, r["label"], r["axis"], k,
                                                                               r.get(k)))
    with open(json_path) as f:
        if len(json.load(f)["rows"]) != len(all_rows):
            problems.append("tradeoff.json: wrong number of rows")
    for p in pngs.values():
        with open(p, "rb") as f:
            if f.read(8) != b"\x89PNG\r\n\x1a\n":
                problems.append(p + ": not a PNG")
    log("%d rows in %.1f s: %s, %s, %s" % (len(all_rows), time.time() - t_start, csv_path, json_path,
                                          ", ".join(pngs.values())))
    for k, v in fits.items():
        if v:
            log("fit %-38s exponent %6.3f  (%d points, rms log residual %.3f)" % (k, v["exponent"], v["points"],
                                                                               v["rms_log_residual"]))
    if problems:
        for p in problems:
            print("tradeoff: malformed output: " + p, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
