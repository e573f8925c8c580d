#!/usr/bin/env python3
"""End-to-end tests of the batchnav program, batchnav_chunk_times and the scripts that drive
them, on tiny budgets (Python 3, standard library only). ctest runs one case per test:

  tests/test_cli.py --batchnav BIN --chunk-times BIN --work DIR CASE
  tests/test_cli.py --list

Each case checks what a user sees against what the docs promise: the rollout CSV's columns and
values (README.md, "Using it"), the actions file's rules (envs/actions_csv.hpp), the pictures
(a PNG decoded here with zlib, an SVG parsed as XML), a tiny training run and its evaluation,
the bench JSON and table, and the messages of bad input. No case asserts a speed: every figure
is only checked to be a positive number, so that the tests pass under the sanitizers and on a
loaded machine."""
import argparse
import csv
import json
import math
import os
import re
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
import zlib

SOURCE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARGS = None
CASES = {}

# app/picture.cpp's colours (path_colour), as the docs describe them: env i in colour i % 10.
PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]


class Failure(Exception):
    pass


def case(f):
    CASES[f.__name__] = f
    return f


def check(cond, msg):
    if not cond:
        raise Failure(msg)


def run(args, rc=0, timeout=600, env=None, prog=None):
    """Runs a program (batchnav by default); checks its exit status; returns (stdout, stderr)."""
    cmd = [prog or ARGS.batchnav] + [str(a) for a in args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ARGS.work)
    if rc is not None and p.returncode != rc:
        raise Failure(f"{' '.join(cmd)}: exit status {p.returncode}, expected {rc}\n"
                      f"stdout:\n{p.stdout[-3000:]}\nstderr:\n{p.stderr[-3000:]}")
    return p.stdout, p.stderr


def error_of(args, *needles):
    """Runs a command that must fail with `batchnav: error: ...` containing every needle."""
    _, err = run(args, rc=1)
    for n in needles:
        check(n in err, f"{' '.join(map(str, args))}: expected {n!r} in the error, got {err!r}")
    return err


def path(name):
    return os.path.join(ARGS.work, name)


def config_of(*args):
    """`batchnav config` as {'section.key': 'value'} (its YAML is two levels deep)."""
    out, _ = run(["config"] + list(args))
    return flat_yaml(out)


def flat_yaml(text):
    """A config's YAML (`batchnav config`, a run's config.yaml) as {'section.key': 'value'}."""
    flat, section = {}, ""
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        m = re.match(r"^(\s*)([\w.]+):\s*(.*)$", line)
        if not m:
            continue
        if not m.group(1):
            section = m.group(2)
            if m.group(3):
                flat[section] = m.group(3).strip('"')
        else:
            flat[f"{section}.{m.group(2)}"] = m.group(3).strip('"')
    return flat


def read_png(name):
    """(width, height, rows of (r, g, b)) of an 8-bit RGB or RGBA PNG, decoded here: chunk CRCs
    checked, IDAT inflated with zlib, the five row filters undone (PNG spec, section 9)."""
    data = open(name, "rb").read()
    check(data[:8] == b"\x89PNG\r\n\x1a\n", f"{name}: no PNG signature")
    pos, idat, ihdr = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        crc = struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])[0]
        check(zlib.crc32(kind + body) == crc, f"{name}: bad CRC in chunk {kind}")
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
        pos += 12 + n
    check(ihdr is not None, f"{name}: no IHDR")
    w, h, depth, colour, _, _, interlace = ihdr
    check(depth == 8 and colour in (2, 6) and interlace == 0, f"{name}: unexpected format {ihdr}")
    bpp = 3 if colour == 2 else 4
    raw = zlib.decompress(idat)
    stride = w * bpp
    check(len(raw) == h * (stride + 1), f"{name}: {len(raw)} bytes of pixels for {w} x {h}")
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
            else:
                check(f == 0, f"{name}: unknown filter {f} on row {y}")
        rows.append([tuple(line[x * bpp:x * bpp + 3]) for x in range(w)])
        prev = line
    return w, h, rows


def read_rollout(name):
    with open(name, newline="") as f:
        r = csv.reader(f)
        return next(r), list(r)


def write_actions(name, rows, header=True):
    with open(path(name), "w") as f:
        if header:
            f.write("step,env,a0,a1\n")
        for r in rows:
            f.write(",".join(map(str, r)) + "\n")
    return path(name)


# ---------------------------------------------------------------------------------- basics
@case
def basics():
    out, _ = run(["--version"])
    check(out.strip() == "batchnav 0.1.0", f"--version: {out!r}")
    _, err = run([], rc=None)
    check("A subcommand is required" in err or "subcommand" in err.lower(), f"no command: {err!r}")
    out, _ = run(["worlds"])
    names = [l.split()[0] for l in out.splitlines()]
    check("tb3_8x8_complex" in names and "cleaning_park" in names and len(names) >= 10,
          f"worlds: {names}")
    for w in names:  # every world listed is one the commands accept
        check(config_of("--world", w)["world"] == w, f"config --world {w}")
    out, _ = run(["config", "--world", "tb3_8x8_complex", "--describe", "sensor.n_rays=30"])
    check(re.search(r"^# derived: 30 LiDAR readings per instance, observation width 36", out, re.M),
          f"config: {out[:200]!r}")
    check(re.search(r"^  n_rays: 30\b", out, re.M), "config: n_rays override not shown")


# ---------------------------------------------------------------------------------- rollout
@case
def rollout_columns():
    envs, steps = 5, 120
    out = path("r.csv")
    _, err = run(["rollout", "--world", "tb3_4x4_complex", "--envs", envs, "--steps", steps,
                  "--seed", 3, "--out", out])
    cfg = config_of("--world", "tb3_4x4_complex")
    n = int(cfg["sensor.n_rays"]) // int(cfg["sensor.pool"])
    header, rows = read_rollout(out)
    want = ["step", "env", "x", "y", "yaw"] + [f"r{k}" for k in range(n)] + \
        ["reward", "terminated", "truncated", "target_x", "target_y", "outcome"]
    check(header == want, f"header {header}, expected {want}")
    check(len(rows) == envs * steps, f"{len(rows)} rows, expected {envs * steps}")
    col = {c: i for i, c in enumerate(header)}
    lo, hi = float(cfg["sensor.range_min"]), float(cfg["sensor.range_max"])
    no_return = float(cfg["sensor.no_return"])
    counts = {1: 0, 2: 0, 3: 0}
    for k, r in enumerate(rows):
        check(len(r) == len(header), f"row {k + 2}: {len(r)} fields")
        check(int(r[col["step"]]) == k // envs and int(r[col["env"]]) == k % envs,
              f"row {k + 2}: step/env {r[:2]} out of order")
        v = [float(x) for x in r]
        check(all(math.isfinite(x) for x in v), f"row {k + 2}: a value that is not finite")
        check(abs(v[col["x"]]) < 3 and abs(v[col["y"]]) < 3, f"row {k + 2}: pose outside the 4x4 room")
        check(-math.pi - 1e-5 <= v[col["yaw"]] <= math.pi + 1e-5, f"row {k + 2}: yaw {v[col['yaw']]}")
        for j in range(n):
            d = v[col[f"r{j}"]]
            check(d == no_return or lo - 1e-6 <= d <= hi + 1e-6, f"row {k + 2}: r{j} = {d}")
        term, trunc, outcome = r[col["terminated"]], r[col["truncated"]], int(r[col["outcome"]])
        check(term in ("0", "1") and trunc in ("0", "1"), f"row {k + 2}: flags {term} {trunc}")
        check(outcome in range(5), f"row {k + 2}: outcome {outcome}")
        check((outcome != 0) == (term == "1" or trunc == "1"), f"row {k + 2}: outcome {outcome} "
              f"with terminated {term}, truncated {trunc}")
        check((outcome == 3) == (trunc == "1"), f"row {k + 2}: a timeout is the truncation")
        if outcome in counts:
            counts[outcome] += 1
    check(counts[2] > 0, "no collision in 600 random robot steps of tb3_4x4_complex")
    check(f"rollout: tb3_4x4_complex, {envs} envs x {steps} steps -> {out} ({counts[1]} arrivals, "
          f"{counts[2]} collisions, {counts[3]} timeouts)" in err, f"summary: {err!r}")
    # Same seed, same file; another thread count too.
    run(["rollout", "--world", "tb3_4x4_complex", "--envs", envs, "--steps", steps, "--seed", 3,
         "--threads", 2, "--out", path("r2.csv")])
    check(open(out, "rb").read() == open(path("r2.csv"), "rb").read(), "2 threads: another CSV")


@case
def rollout_actions_file():
    # The documented mapping: a0 in [0, 1] -> v = a0 * v_max, a1 in [-1, 1] -> w = a1 * w_max.
    cfg = config_of("--world", "tb3_8x8_simple")
    dt, v_max = float(cfg["sim.dt"]), float(cfg["robot.v_max"])
    steps = 20
    rows = []
    for s in range(steps):  # the envs of a step in any order
        rows += [(s, 2, 0.5, 0), (s, 0, 0, 0), (s, 1, 1, 0)]
    actions = write_actions("straight.csv", rows)
    out = path("straight_out.csv")
    run(["rollout", "--world", "tb3_8x8_simple", "--envs", 3, "--steps", steps, "--actions",
         actions, "--out", out, "sensor.noise=0"])
    header, got = read_rollout(out)
    col = {c: i for i, c in enumerate(header)}
    sx, sy = float(cfg["start.x"]), float(cfg["start.y"])
    for env, a0 in ((0, 0.0), (1, 1.0), (2, 0.5)):
        pts = [(float(r[col["x"]]), float(r[col["y"]]), float(r[col["yaw"]]))
               for r in got if int(r[col["env"]]) == env]
        check(len(pts) == steps, f"env {env}: {len(pts)} rows")
        prev = (sx, sy)
        for t, (x, y, _) in enumerate(pts):
            d = math.hypot(x - prev[0], y - prev[1])
            check(abs(d - a0 * v_max * dt) < 1e-4, f"env {env} step {t}: moved {d} m, expected "
                  f"{a0 * v_max * dt} (a0 {a0} x v_max {v_max} x dt {dt})")
            prev = (x, y)
        check(max(abs(p[2] - pts[0][2]) for p in pts) < 1e-5, f"env {env}: turned with a1 = 0")


@case
def rollout_actions_errors():
    def fails(rows, *needles, envs=1, steps=2, header=True):
        f = write_actions("bad.csv", rows, header)
        out = path("bad_out.csv")
        if os.path.exists(out):
            os.remove(out)
        error_of(["rollout", "--world", "tb3_4x4_simple", "--envs", envs, "--steps", steps,
                  "--actions", f, "--out", out], *[n.replace("FILE", f) for n in needles])
        check(not os.path.exists(out), "a failed rollout left its output behind")

    fails([(0, 0, "nan", 0), (1, 0, 0, 0)], "FILE:2: a0 'nan' is not finite")
    fails([(0, 0, 0, "inf"), (1, 0, 0, 0)], "FILE:2: a1 'inf' is not finite")
    fails([(0, 0, "1e40", 0), (1, 0, 0, 0)], "FILE:2: a0 '1e40' is out of the range of a float")
    fails([("99999999999999999999", 0, 0, 0)], "FILE:2: step '99999999999999999999' is out of range")
    fails([(0, 0, 0, 0, 0)], "FILE:2: expected 4 fields step,env,a0,a1")
    fails([(0, 0, 0)], "FILE:2: expected 4 fields step,env,a0,a1")
    fails([(0, 0, 0, 0), (0, 0, 0, 0)], "FILE:3: a second row for step 0, env 0 (the first is on line 2)")
    fails([(1, 0, 0, 0), (0, 0, 0, 0)], "FILE:2: a row for step 1 while step 0 has no row for env 0")
    fails([(0, 0, 0, 0), (0, 1, 0, 0), (2, 0, 0, 0), (1, 0, 0, 0)],
          "FILE:4: a row for step 2 while step 1 has no row for env 0", envs=2)
    fails([(0, 0, 0, 0), (1, 0, 0, 0), (0, 0, 0, 0)], "FILE:4: step 0 comes after step 1 (line 3)",
          steps=1)
    fails([(0, 5, 0, 0)], "FILE:2: env 5 is outside [0, 1]", envs=2)
    fails([(0, 0, 0, 0)], "FILE:2: the file ends without a row for step 1, env 0")
    os.makedirs(path("a_folder"), exist_ok=True)
    error_of(["rollout", "--world", "tb3_4x4_simple", "--actions", path("a_folder"), "--out",
              path("x.csv")], f"{path('a_folder')}: is a folder, not an actions file")
    error_of(["rollout", "--world", "tb3_4x4_simple", "--actions", path("none.csv"), "--out",
              path("x.csv")], f"{path('none.csv')}: cannot open the actions file")
    # A rollout of 10^8 steps with a 3-step file stops at the fourth step, at once: the file is
    # read a step at a time, not first into steps x envs actions.
    f = write_actions("short.csv", [(s, 0, 0.5, 0) for s in range(3)])
    t0 = time.monotonic()
    error_of(["rollout", "--world", "tb3_4x4_simple", "--envs", 1, "--steps", 100000000,
              "--actions", f, "--out", path("huge.csv")],
             f"{f}:4: the file ends without a row for step 3, env 0")
    check(time.monotonic() - t0 < 60, "10^8 steps with a 3-step file took a minute")
    check(not os.path.exists(path("huge.csv")), "a failed rollout left its output behind")


@case
def rollout_bad_inputs():
    out = path("x.csv")
    error_of(["rollout", "--world", "nope", "--out", out], "unknown world 'nope'")
    error_of(["rollout", "--world", "tb3_4x4_simple", "nope.key=1", "--out", out],
             "unknown config key 'nope.key'")
    error_of(["rollout", "--world", "tb3_4x4_simple", "sensor.n_rays=0", "--out", out],
             "invalid value '0' for sensor.n_rays", "[1, 2048]")
    error_of(["rollout", "--world", "tb3_4x4_simple", "--envs", 1000, "--steps", 1000000,
              "--out", out], "more than the 2e8 a rollout CSV may have")
    _, err = run(["rollout", "--world", "tb3_4x4_simple", "--steps", 0, "--out", out], rc=None)
    check("--steps" in err, f"--steps 0: {err!r}")
    check(not os.path.exists(out), "a failed rollout left its output behind")


# ---------------------------------------------------------------------------------- render
@case
def render_png():
    out = path("paths.png")
    _, err = run(["render", "--world", "robotis_stage4", "--envs", 4, "--steps", 150, "--out", out])
    check(f"render: robotis_stage4, 4 envs x 150 steps -> {out}" in err, f"summary: {err!r}")
    w, h, rows = read_png(out)
    check((w, h) == (800, 800), f"{w} x {h}, expected 800 x 800")
    colours = {}
    for row in rows:
        for px in row:
            colours[px] = colours.get(px, 0) + 1
    for env in range(4):  # each env's path and targets in its colour
        check(colours.get(PALETTE[env], 0) >= 10, f"env {env}: {colours.get(PALETTE[env], 0)} "
              f"pixels of its colour {PALETTE[env]}")
    check(colours.get(PALETTE[4], 0) == 0, "a fifth env's colour with 4 envs")
    check(colours.get((68, 68, 68), 0) > 1000, "no walls")
    check(colours.get((0, 0, 0), 0) > 0, "no start circle or scale bar")
    check(len(colours) > 50, f"{len(colours)} colours: no anti-aliasing?")
    # The scale bar: a black horizontal bar in the bottom strip.
    bar = [x for x, px in enumerate(rows[h - 16]) if px == (0, 0, 0)]
    check(len(bar) > 50 and bar[0] < 20, f"no scale bar at the bottom left ({len(bar)} px)")
    error_of(["render", "--world", "robotis_stage4", "--out", path("paths.jpg")],
             f"{path('paths.jpg')}: unknown picture format (use .svg or .png)")
    # A directory as --out fails before the rollout.
    os.makedirs(path("a_dir.png"), exist_ok=True)
    _, err = run(["render", "--world", "robotis_stage4", "--envs", 4096, "--steps", 100000,
                  "--out", path("a_dir.png")], rc=1, timeout=60)
    check(f"{path('a_dir.png')}: is a directory" in err, f"a directory as --out: {err!r}")
    # 4096 envs x 100000 steps as an SVG: about 67 GiB of paths and drawing, refused at once
    # (where the machine has that much, the render would run: not tried).
    if available_memory() < 60 * 2**30:
        _, err = run(["render", "--world", "robotis_stage4", "--envs", 4096, "--steps", 100000,
                      "--out", path("big.svg")], rc=1, timeout=60)
        check("render of run.n_envs = 4096 x --steps 100000" in err and "needs about" in err,
              f"4096 x 100000: {err!r}")


@case
def render_svg():
    out = path("paths.svg")
    run(["render", "--world", "cleaning_park", "--envs", 3, "--steps", 100, "--out", out])
    root = ET.parse(out).getroot()
    check(root.tag == "{http://www.w3.org/2000/svg}svg", f"root element {root.tag}")
    check(root.get("width") in ("800", "800px") and root.get("height") in ("800", "800px"),
          f"size {root.get('width')} x {root.get('height')}")
    text = open(out).read()
    for env in range(3):
        check(_svg_has_colour(text, PALETTE[env]), f"env {env}: colour {PALETTE[env]} not in the SVG")


def _svg_has_colour(text, rgb):
    # Cairo writes colours as rgb(p%, q%, r%) with several decimals.
    for m in re.finditer(r"rgb\(([\d.]+)%,\s*([\d.]+)%,\s*([\d.]+)%\)", text):
        if all(abs(float(m.group(i + 1)) * 2.55 - rgb[i]) < 0.6 for i in range(3)):
            return True
    return False


# ---------------------------------------------------------------------------------- train, eval
EVAL_FIELDS = ["world", "checkpoint", "arrival_radius_m", "episodes", "success_rate",
               "collision_rate", "timeout_rate", "impassable_rate", "targets_per_episode",
               "mean_targets_collected", "mean_path_length_m", "mean_steps",
               "mean_time_to_target_s", "mean_steps_all"]


def check_eval(d, episodes, world):
    for k in EVAL_FIELDS:
        check(k in d, f"eval JSON: no {k}: {d}")
    check(d["world"] == world and d["episodes"] == episodes, f"eval JSON: {d}")
    rates = [d[k] for k in ("success_rate", "collision_rate", "timeout_rate", "impassable_rate")]
    check(all(0 <= r <= 1 for r in rates) and abs(sum(rates) - 1) < 1e-9, f"rates {rates}")


@case
def train_eval():
    run_dir = path("run")
    shutil.rmtree(run_dir, ignore_errors=True)
    _, err = run(["train", "--preset", "tb3_4x4_simple_ppo_mlp_fast", "--steps", 9000, "--out",
                  run_dir, "--quiet", "train.eval_episodes=10"])
    for f in ("config.yaml", "episodes.csv", "updates.csv", "eval.json", "checkpoint/checkpoint.json"):
        check(os.path.exists(os.path.join(run_dir, f)), f"the run folder lacks {f}")
    check_eval(json.load(open(os.path.join(run_dir, "eval.json"))), 10, "tb3_4x4_simple")
    error_of(["train", "--preset", "tb3_4x4_simple_ppo_mlp_fast", "--steps", 9000, "--out",
              run_dir], "already holds a run", "--resume")
    error_of(["train", "--resume", run_dir, "--steps", 5], "--resume continues a run with its own config")
    out, _ = run(["eval", "--checkpoint", run_dir, "--episodes", 12, "--json", path("e.json"),
                  "--render", path("e.png")])
    d = json.loads(out)
    check(d == json.load(open(path("e.json"))), "eval: stdout and --json differ")
    check_eval(d, 12, "tb3_4x4_simple")
    w, h, _ = read_png(path("e.png"))
    check((w, h) == (800, 800), f"eval --render: {w} x {h}")
    out, _ = run(["eval", "--checkpoint", os.path.join(run_dir, "checkpoint"), "--episodes", 12,
                  "--world", "tb3_4x4_complex"])
    check_eval(json.loads(out), 12, "tb3_4x4_complex")
    error_of(["eval", "--checkpoint", run_dir, "--world", "tb3_4x4_simple", "sensor.n_rays=20"],
             "-wide observations")
    error_of(["eval", "--checkpoint", path("no_run")], "no_run")
    eval_inputs(run_dir)
    out, _ = run(["train", "--list"])
    check("tb3_4x4_simple_ppo_mlp_fast" in out, "train --list")


@case
def train_run_folder():
    """The run folder through the program: a foreign folder refused unless --force, a second
    writer refused naming the first's PID, Ctrl-C (SIGINT) ending with a checkpoint and exit
    status 130, and --resume (with --threads) taking the run to its end."""
    fast = ["--preset", "tb3_4x4_simple_ppo_mlp_fast", "--envs", 16]
    mine = path("mine")
    shutil.rmtree(mine, ignore_errors=True)
    os.makedirs(mine)
    with open(os.path.join(mine, "notes.txt"), "w") as f:
        f.write("my notes\n")
    error_of(["train", *fast, "--steps", 2048, "--out", mine, "--quiet"],
             "is not empty and holds no batchnav run", "--force")
    check(sorted(os.listdir(mine)) == ["notes.txt"], f"a refused run wrote: {os.listdir(mine)}")
    run(["train", *fast, "--steps", 2048, "--out", mine, "--quiet", "--force"])
    check(open(os.path.join(mine, "notes.txt")).read() == "my notes\n", "--force: notes.txt")
    # A long run, stopped with SIGINT once it has written a progress line.
    d = path("sigint")
    shutil.rmtree(d, ignore_errors=True)
    cmd = [ARGS.batchnav, "train", *map(str, fast), "--steps", "4000000", "--out", d,
           "train.progress_s=0.2"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=ARGS.work)
    first = p.stdout.readline()  # "train: ... -> DIR"
    p.stdout.readline()          # a progress line: the run is under way
    try:
        error_of(["train", "--resume", d], "is in use by process " + str(p.pid), "a training run")
        error_of(["train", *fast, "--out", d], "is in use by process " + str(p.pid))
    finally:
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=300)
    check(p.returncode == 130, f"SIGINT: exit status {p.returncode}\n{first}{out}{err}")
    check("SIGINT: stopping at the next update boundary" in out, out)
    check(f"continue with `batchnav train --resume {d}`" in out, out)
    steps = json.load(open(os.path.join(d, "checkpoint", "checkpoint.json")))["env_steps"]
    check(0 < steps < 4000000, f"checkpoint at {steps} env steps")
    check(not os.path.exists(os.path.join(d, "eval.json")), "a stopped run was evaluated")
    error_of(["train", "--resume", d, "--steps", 10], "--resume continues a run")
    # Resumed on another thread count (applied: the start line says so), then SIGTERM.
    p = subprocess.Popen([ARGS.batchnav, "train", "--resume", d, "--threads", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ARGS.work)
    check("2 thread(s)" in p.stdout.readline(), "--threads with --resume")
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=300)
    check(p.returncode == 143, f"SIGTERM: exit status {p.returncode}\n{out}{err}")


@case
def outputs_that_are_not_files():
    """rollout --out to /dev/null, a FIFO and /dev/stdout: written in place, never replaced."""
    base = ["rollout", "--world", "tb3_4x4_simple", "--envs", 2, "--steps", 3, "--seed", 1]
    run(base + ["--out", "/dev/null"])
    check(os.path.exists("/dev/null") and not os.path.isfile("/dev/null"), "/dev/null replaced")
    out, _ = run(base + ["--out", "/dev/stdout"])
    check(out.count("\n") >= 7 and out.splitlines()[0].startswith("step,env,x,y"), out[:200])
    fifo = path("pipe")
    if os.path.exists(fifo):
        os.remove(fifo)
    os.mkfifo(fifo)
    p = subprocess.Popen([ARGS.batchnav] + [str(a) for a in base] + ["--out", fifo],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         cwd=ARGS.work)
    with open(fifo) as f:
        got = f.read()
    p.wait(timeout=60)
    check(p.returncode == 0, f"rollout to a FIFO: {p.returncode} {p.stderr.read()}")
    check(got == out, "the FIFO got other rows than /dev/stdout")
    check(os.path.exists(fifo) and not os.path.isfile(fifo), "the FIFO was replaced by a file")


def available_memory():
    """MemAvailable + SwapFree of /proc/meminfo in bytes, as core/memory.cpp reads them."""
    kib = 0
    with open("/proc/meminfo") as f:
        for line in f:
            key, value = line.split()[:2]
            if key in ("MemAvailable:", "SwapFree:"):
                kib += int(value)
    return kib * 1024


def fails_up_front(args, *needles):
    """A command that must fail before its work: nothing on stdout, the error on stderr."""
    out, _ = run(args, rc=1)
    check(out == "", f"{' '.join(map(str, args))}: printed {out!r} before failing")
    error_of(args, *needles)


def eval_inputs(run_dir):
    """eval's inputs that used to fail late or unclearly, on a trained run."""
    # The checkpoint folder with a trailing slash is the run folder.
    out, _ = run(["eval", "--checkpoint", os.path.join(run_dir, "checkpoint") + "/",
                  "--episodes", 3])
    check(json.loads(out)["checkpoint"] == run_dir, f"checkpoint/ with a slash: {out}")
    # Outputs that cannot be written fail before the evaluation.
    os.makedirs(path("a_dir.json"), exist_ok=True)
    os.makedirs(path("a_dir.png"), exist_ok=True)
    fails_up_front(["eval", "--checkpoint", run_dir, "--json", path("a_dir.json")],
                   f"{path('a_dir.json')}: is a directory")
    fails_up_front(["eval", "--checkpoint", run_dir, "--render", path("a_dir.png")],
                   f"{path('a_dir.png')}: is a directory")
    fails_up_front(["eval", "--checkpoint", run_dir, "--json", path("no_such_dir/e.json")],
                   "does not exist")
    fails_up_front(["eval", "--checkpoint", run_dir, "--render", path("e.jpg")],
                   "unknown picture format")
    # 2^20 episodes of 10^6 steps, each path kept for --render: terabytes, refused at once.
    fails_up_front(["eval", "--checkpoint", run_dir, "--episodes", 1048576, "--render",
                    path("e.png"), "env.max_steps=1000000"],
                   "eval --episodes 1048576 with --render needs about", "GiB this machine has")
    # A run folder whose name holds a quote and a backslash: eval.json stays valid JSON.
    odd = path('run "quoted" \\ back')
    shutil.rmtree(odd, ignore_errors=True)
    shutil.copytree(run_dir, odd)
    out, _ = run(["eval", "--checkpoint", odd, "--episodes", 3, "--json", path("odd.json")])
    check(json.loads(out)["checkpoint"] == odd, f"odd path: {out}")
    check(json.load(open(path("odd.json")))["checkpoint"] == odd, "odd path in --json")


@case
def train_ddpg():
    run_dir = path("ddpg")
    shutil.rmtree(run_dir, ignore_errors=True)
    run(["train", "--preset", "tb3_4x4_simple_ddpg_fast", "--steps", 3000, "--out", run_dir,
         "--quiet", "train.eval_episodes=5"])
    out, _ = run(["eval", "--checkpoint", run_dir, "--episodes", 5, "--render", path("d.svg")])
    check_eval(json.loads(out), 5, "tb3_4x4_simple")
    ET.parse(path("d.svg"))


# ---------------------------------------------------------------------------------- bench
@case
def bench_named_cases():
    # One JSON row per case, each with its Box2D figure, and the 2-thread row (only it) with its
    # side-by-side 1-thread figure, measured on each CPU in turn where there are two or more.
    f = path("bench_cases.json")
    out, _ = run(["bench", "--world", "tb3_4x4_simple", "--envs", 64, "--threads", 1, 2,
                  "--seconds", 0.06, "--json", f])
    d = json.load(open(f))
    rows = [r for r in d["rows"] if r["mode"] == "env"]
    check(len(rows) == 2 and len(d["rows"]) == 2, f"{len(d['rows'])} rows")
    check(d["learner_rows"] == [], "learner rows in a named-case run")
    for r in rows:
        check(r["world"] == "tb3_4x4_simple" and r["n_envs"] == 64 and r["n_rays"] == 10, str(r))
        check(r["steps_per_s"] > 0 and r["box2d_steps_per_s"] > 0, f"a figure is missing: {r}")
        check(abs(r["speedup_vs_box2d"] - r["steps_per_s"] / r["box2d_steps_per_s"]) <=
              1e-9 * r["speedup_vs_box2d"], f"speedup_vs_box2d: {r}")
        check((r["one_thread_steps_per_s"] > 0) == (r["threads"] == 2), f"1-thread figure: {r}")
    p = subprocess.run([sys.executable, os.path.join(SOURCE, "tests", "check_bench_json.py"), f],
                       capture_output=True, text=True)
    check(p.returncode == 0, f"check_bench_json.py: {p.stdout}{p.stderr}")
    table = [l for l in out.splitlines() if l.startswith("tb3_4x4_simple")]
    check(len(table) == 2, f"table: {out}")


@case
def bench_markdown():
    # docs/BENCHMARKS.md's table from the JSON: the 2-thread row with its gain over 1 thread and,
    # with two CPUs or more, the 1-thread figure of each.
    f = path("bench_markdown.json")
    run(["bench", "--world", "tb3_4x4_simple", "--envs", 64, "--threads", 2, "--seconds", 0.03,
         "--json", f])
    out, _ = run([os.path.join(SOURCE, "scripts", "bench_markdown.py"), f], prog=sys.executable)
    line = [l for l in out.splitlines() if l.startswith("| tb3_4x4_simple | 10 | 64 | 2 |")]
    check(len(line) == 1 and re.search(r"\| [0-9]+\.[0-9]{2} \| ", line[0]), f"markdown: {out}")
    if json.load(open(f))["rows"][0]["one_thread_per_cpu"]:
        check(re.search(r"\| CPU [0-9]+: [0-9.e+]+, CPU [0-9]+: [0-9.e+]+ \|$", line[0]), line[0])
    else:
        check(line[0].endswith("| - |"), line[0])
    # A figure written as null (it was not finite) reads as none: "-".
    d = json.load(open(f))
    d["rows"][0]["steps_per_s"] = None
    d["rows"][0]["speedup_vs_box2d"] = None
    json.dump(d, open(path("null.json"), "w"))
    out, _ = run([os.path.join(SOURCE, "scripts", "bench_markdown.py"), path("null.json")],
                 prog=sys.executable)
    line = [l for l in out.splitlines() if l.startswith("| tb3_4x4_simple | 10 | 64 | 2 |")]
    check(len(line) == 1 and "| no | - | " in line[0] and re.search(r"\| [0-9.e+]+ \| - \| ", line[0]),
          f"markdown with nulls: {out}")


@case
def bench_bad_inputs():
    error_of(["bench", "--world", "nope"], "unknown world 'nope'")
    error_of(["bench", "--learners-only", "--envs", 64], "--learners-only measures no env cases")
    error_of(["bench", "--no-learners", "--torch-json", path("t.json")], "--torch-json")
    error_of(["bench", "--time-to-target", "--quick"], "--time-to-target runs only")
    error_of(["bench", "--seeds", 2], "--seeds and --target belong to --time-to-target")
    error_of(["bench", "--time-to-target", "--preset", "nope"], "nope")
    with open(path("t.json"), "w") as f:
        f.write("[{\"algo\": \"ddpg\", ")
    error_of(["bench", "--learners-only", "--torch-json", path("t.json")], f"{path('t.json')}: not JSON")
    # An output that cannot be written fails before minutes of measuring.
    fails_up_front(["bench", "--json", path("no_such_dir/b.json")],
                   f"{path('no_such_dir/b.json')}: its folder", "does not exist")


@case
def bench_time_to_target():
    # Each seed on 1 and 2 threads: the same env steps (the learners' results do not depend on
    # the thread count), one evaluation per reached run at target 0 (the first), and the table's
    # "steps as 1 thread" column says they agree. A run's wall time excludes its evaluations.
    f = path("ttt.json")
    out, _ = run(["bench", "--time-to-target", "--preset", "tb3_4x4_simple_ddpg_fast", "--seeds", 2,
                  "--target", 0, "--json", f])
    d = json.load(open(f))["time_to_target"]
    check(d["target_success"] == 0 and d["episodes"] == 200 and d["eval_every"] == 4096, str(d))
    rows = d["rows"]
    check([r["threads"] for r in rows] == [1, 2], f"rows: {rows}")
    for r in rows:
        check(r["preset"] == "tb3_4x4_simple_ddpg_fast" and r["world"] == "tb3_4x4_simple" and
              r["budget"] == 300000 and r["reached"] == 2, str(r))
        check([x["seed"] for x in r["runs"]] == [1, 2], str(r))
        for x in r["runs"]:
            check(x["reached"] and x["evaluations"] == 1 and x["train_s"] > 0 and x["eval_s"] > 0,
                  str(x))
            # The first update boundary at or after 4096 steps (32 instances a step).
            check(4096 <= x["env_steps"] < 4096 + 32 * 1000, str(x))
    check([x["env_steps"] for x in rows[0]["runs"]] == [x["env_steps"] for x in rows[1]["runs"]],
          f"env steps differ by thread count: {rows}")
    line = [l for l in out.splitlines() if l.startswith("tb3_4x4_simple_ddpg_fast") and " 2 " in l]
    check(len(line) == 1 and line[0].rstrip().endswith("yes"), f"table: {out}")


def fake_python(name, torch_ok):
    """An interpreter for scripts/bench_learners: `-c "import torch"` succeeds or fails, and the
    PyTorch script's run writes fixed rows and the OPENBLAS variables it was given."""
    f = path(name)
    with open(f, "w") as o:
        o.write(f"""#!{sys.executable}
import json, os, sys
if sys.argv[1] == "-c":
    sys.exit(0 if {torch_ok} else 1)
args = sys.argv[2:]
blas = "OpenBLAS 0.3.21 core=Haswell"
rows = [{{"impl": "pytorch", "algo": "sgemm", "network": "1024x1024", "minibatch": 1024, "threads": 1, "gflops": 50, "blas": blas}},
        {{"impl": "pytorch", "algo": "ddpg", "network": "mlp400-300", "minibatch": 100, "threads": 1, "updates_per_s": 10.0, "blas": blas}},
        {{"impl": "pytorch", "algo": "ppo", "network": "residual", "minibatch": 8000, "threads": 1, "epoch_s": 100.0, "blas": blas}}]
json.dump(rows, open(args[args.index("--json") + 1], "w"))
open({path(name + ".env")!r}, "w").write(json.dumps({{k: v for k, v in os.environ.items() if k.startswith("OPENBLAS")}}))
print("fake torch run", args)
""")
    os.chmod(f, 0o755)
    return f


@case
def bench_learners_script():
    # scripts/bench_learners: PyTorch's rows and batchnav's in one invocation, both without the
    # OPENBLAS variables, and the table's ratio beside each row PyTorch measured.
    py = fake_python("fake_python", True)
    env = dict(os.environ, OPENBLAS_CORETYPE="Haswell", OPENBLAS_L2_SIZE="512")
    script = os.path.join(SOURCE, "scripts", "bench_learners")
    f = path("learners.json")
    out, err = run([script, "--quick", "--python", py, "--bin", ARGS.batchnav, "--json", f],
                   env=env, prog=sys.executable)
    check(json.load(open(path("fake_python.env"))) == {}, "the PyTorch script saw OPENBLAS variables")
    check("OPENBLAS_CORETYPE=" not in err, f"batchnav saw the OPENBLAS variables: {err}")
    check("measuring with OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE unset" in err, err)
    ours = {}
    for line in out.splitlines():
        m = re.match(r"^(ddpg|ppo|inference)\s+(\S+)\s+(\d+)\s+1\s+([0-9.e+-]+) \S+\s+(\S+)\s+(\S+)"
                     r"\s+-(\s+3: \[\S+, \S+\])?$", line)
        if m:
            ours[(m.group(1), m.group(2), int(m.group(3)))] = (float(m.group(4)), m.group(5), m.group(6))
    check(len(ours) == 9, f"learner table: {out}")
    ddpg = ours[("ddpg", "mlp400-300", 100)]
    check(ddpg[1] == "10" and abs(float(ddpg[2]) - ddpg[0] / 10.0) <= 0.006 * ddpg[0] / 10 + 0.005,
          f"ddpg 100 row: {ddpg}")
    ppo = ours[("ppo", "residual", 8000)]
    check(ppo[1] == "100" and abs(float(ppo[2]) - 100.0 / ppo[0]) <= 0.006 * 100 / ppo[0] + 0.005,
          f"ppo residual row: {ppo}")
    check(ours[("ddpg", "mlp400-300", 64)][1:] == ("-", "-"), "a row PyTorch did not measure")
    d = json.load(open(f))
    impls = sorted({r["impl"] for r in d["learner_rows"]})
    # batchnav: ddpg 3 and ppo 2 rows on 1 and 2 threads, inference 4 on 1; PyTorch's 2.
    check(impls == ["batchnav", "pytorch"] and len(d["learner_rows"]) == 16,
          f"learner_rows: {d['learner_rows']}")
    two = [r for r in d["learner_rows"] if r["impl"] == "batchnav" and r["threads"] == 2]
    check(len(two) == 5 and all(len(r["windows"]) == 3 for r in two), f"2-thread rows: {two}")
    # Without PyTorch: said clearly, batchnav's rows alone.
    py = fake_python("no_torch_python", False)
    out, err = run([script, "--quick", "--python", py, "--bin", ARGS.batchnav], env=env,
                   prog=sys.executable)
    check("PyTorch is missing" in err and "python3-torch" in err, f"no torch: {err}")
    check(re.search(r"^ddpg\s+mlp400-300\s+100\s+1\s+\S+ upd/s\s+-\s+-\s+-\s+3: \[", out, re.M), out)


# ---------------------------------------------------------------------------------- chunk times
@case
def chunk_times_one_row_per_chunk():
    # One row per chunk (1024 robots in chunks of 128, on 2 threads); it exits non-zero if the
    # probe missed a chunk in any step.
    out, _ = run(["--envs", 1024, "--threads", 2, "--steps", 30], prog=ARGS.chunk_times)
    lines = out.splitlines()
    check("1024 robots, 2 threads (the step used 2), 30 steps" in lines[0], lines[0])
    check(len([l for l in lines if re.match(r"^ +[0-9]+ +[0-9]+-[0-9]+ ", l)]) == 8, out)


@case
def chunk_times_split():
    out, _ = run(["--split", "--envs", 256, "--steps", 20], prog=ARGS.chunk_times)
    rows = [l for l in out.splitlines()
            if re.match(r"^(one env|2 envs|the same, meeting) .* [0-9][.][0-9]{3}e[+][0-9]{2}", l)]
    check(len(rows) == 4, out)


@case
def chunk_times_step_times():
    # A row of step times for 1 and for 2 threads (1024 robots: the step uses both), then their
    # ratios.
    out, _ = run(["--step-times", "--envs", 1024, "--steps", 40], prog=ARGS.chunk_times)
    lines = out.splitlines()
    check("1024 robots, 10 rounds of 4 steps" in lines[0], lines[0])
    rows = [l for l in lines
            if re.match(r"^ +([12]) +[12]( +[0-9]+[.][0-9]){6} +[0-9][.0-9]*e[+][0-9]{2}$", l)]
    check(len(rows) == 2 and re.match(r"^ +1 +1 ", rows[0]) and re.match(r"^ +2 +2 ", rows[1]), out)
    check(re.match(r"^1 thread over 2 threads: min [0-9.]+ x, p10 [0-9.]+ x, median [0-9.]+ x$",
                   lines[-1]), lines[-1])


# ---------------------------------------------------------------------------------- sweep
# Under the sanitizers (BATCHNAV_SANITIZED=1, scripts/test) the sweeps train a quarter as long:
# PPO rollouts of 32 steps per env (2048 env steps) instead of 128 (8192).
SANITIZED = os.environ.get("BATCHNAV_SANITIZED") == "1"
ROLLOUT = 2048 if SANITIZED else 8192
SWEEP_SET = "{train.eval_episodes: %d%s}" % (20 if SANITIZED else 50,
                                             ", ppo.steps_per_env: 32" if SANITIZED else "")


def tiny_sweep(name):
    """The tiny sweep with successive halving: 4 points x 2 seeds, rungs of `budget / 2` and
    `budget` env steps (trials stop at the next rollout's end: ROLLOUT and 2 ROLLOUT)."""
    budget = 3000 if SANITIZED else 12000
    return write_spec(name, f"""\
base: tb3_4x4_simple_ppo_mlp_fast
set: {SWEEP_SET}
budget: {budget}
seeds: [1, 2]
search: grid
params:
  reward.arrive: [80, 160]
  reward.collision: {{min: -200, max: -50, num: 2}}
metric: eval.success_rate
tiebreak: eval.mean_steps
halving: {{eta: 2, min_budget: {budget // 2}}}
"""), budget


def flat_sweep(name, arrive="[80]"):
    """A sweep of one rollout per trial, one seed, no halving: about 2 s a trial."""
    return write_spec(name, f"""\
base: tb3_4x4_simple_ppo_mlp_fast
set: {SWEEP_SET}
budget: {ROLLOUT}
seeds: [1]
params:
  reward.arrive: {arrive}
metric: eval.success_rate
""")


def write_spec(name, text):
    f = path(name)
    with open(f, "w") as o:
        o.write(text)
    return f


def human_steps(v):
    """learners/sweep/sweep.cpp's human(): 6000 -> 6.0k, 1.2e6 -> 1.20M."""
    return f"{v / 1e6:.2f}M" if v >= 1e6 else f"{v / 1e3:.1f}k" if v >= 1e3 else f"{v:.0f}"


def read_csv_dicts(name):
    with open(name, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        return header, [dict(zip(header, row)) for row in r]


def sweep_report(d, *extra):
    """`sweep report D --no-figures`: {file: (header, rows)} of its CSV files."""
    out, _ = run(["sweep", "report", d, "--no-figures", *extra])
    rep = extra[extra.index("--out") + 1] if "--out" in extra else os.path.join(d, "report")
    check(f"sweep report: wrote {rep}/{{report.md,report.json,points.csv,trials.csv,rungs.csv,"
          f"metrics.csv}}" in out, f"sweep report: {out[-500:]!r}")
    return {n: read_csv_dicts(os.path.join(rep, n + ".csv"))
            for n in ("points", "trials", "rungs", "metrics")}


def up_to_rollout(steps):
    return -(-steps // ROLLOUT) * ROLLOUT


def has_matplotlib():
    for py in ("python3", "/usr/bin/python3"):
        try:
            if subprocess.run([py, "-c", "import matplotlib, numpy"], capture_output=True,
                              timeout=60).returncode == 0:
                return True
        except OSError:
            pass
    return False


WORKER_LINE = re.compile(r"^sweep: worker ([01]): trial (\d+) \((.*), seed (\d+)\) "
                         r"(?:rung (\d+) at (\S+) env steps in \S+|failed: (.*))$")
PROGRESS_LINE = re.compile(r"^sweep: (\d+)/(\d+) done, (\d+) running, (\d+) queued"
                           r"(?:, (\d+) waiting)?(?:, (\d+) pruned)?(?:, (\d+) failed)?"
                           r"(?: \| best: .+ \(\d seeds?, rung \d\))? \| [0-9.]+[kM]? env steps"
                           r"(?:, ETA \S+)?$")


def worker_lines(out):
    return [m.groups() for m in map(WORKER_LINE.match, out.splitlines()) if m]


@case
def sweep_run_status_report():
    """The tiny sweep with successive halving from start to end: its output, the store, the
    trial run folders, `sweep status`, `sweep report` and its files, and a second run of the
    same command that finds everything done."""
    spec, budget = tiny_sweep("tiny.yaml")
    d = path("sw")
    r0, r1 = up_to_rollout(budget // 2), up_to_rollout(budget)
    cmd = ["sweep", spec, "--out", d, "--workers", 2, "--progress", 0.5]
    out, _ = run(cmd)
    lines = out.splitlines()
    check(lines[0] == f"sweep: {d}: 4 points x 2 seeds, grid search, rungs "
          f"{human_steps(budget // 2)} {human_steps(budget)} env steps; 2 workers x 1 threads",
          f"first line: {lines[0]!r}")
    check(lines[-1] == f"sweep: done: `batchnav sweep report {d}` for the tables and figures",
          f"last line: {lines[-1]!r}")
    progress = [PROGRESS_LINE.match(l) for l in lines if PROGRESS_LINE.match(l)]
    check(len(progress) >= 2, f"no progress lines every 0.5 s:\n{out}")
    check(lines[-2].startswith("sweep: 4/8 done, 0 running, 0 queued, 4 pruned | best: ") and
          PROGRESS_LINE.match(lines[-2]), f"final progress line: {lines[-2]!r}")
    done_units = {}
    for w, trial, label, seed, rung, steps, failed in worker_lines(out):
        check(failed is None, f"trial {trial} failed: {failed}")
        check(re.match(r"^reward\.arrive=(80|160) reward\.collision=(-200|-50)$", label), label)
        key = (int(trial), int(rung))
        check(key not in done_units, f"trial {trial} finished rung {rung} twice:\n{out}")
        done_units[key] = steps
    check(sorted(t for t, r in done_units if r == 0) == list(range(1, 9)),
          f"the trials that finished rung 0: {sorted(done_units)}")
    check(len([1 for t, r in done_units if r == 1]) == 4, f"rung 1: {sorted(done_units)}")
    check(all(s == human_steps(r0 if r == 0 else r1) for (t, r), s in done_units.items()),
          f"env steps at the rungs' ends: {done_units}")
    # The store: an SQLite file marked as a batchnav sweep store, with the documented tables.
    store = os.path.join(d, "sweep.sqlite")
    check(os.path.isfile(store), "no sweep.sqlite")
    import sqlite3
    con = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    try:
        app = con.execute("PRAGMA application_id").fetchone()[0]
        version = con.execute("PRAGMA user_version").fetchone()[0]
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        statuses = dict(con.execute("SELECT id, status FROM trials"))
    finally:
        con.close()
    with open(os.path.join(SOURCE, "learners", "sweep", "store.hpp")) as f:
        want = int(re.search(r"kSchemaVersion = (\d+);", f.read()).group(1))
    check(app == 0x424E5357 and version == want,
          f"application_id {app:#x}, user_version {version} (store.hpp: {want})")
    check({"sweep", "points", "trials", "rungs", "metrics", "evals"} <= tables, f"tables {tables}")
    check(len(statuses) == 8, f"trials in the store: {statuses}")
    # The report.
    figures = has_matplotlib()
    out, _ = run(["sweep", "report", d] + ([] if figures else ["--no-figures"]))
    rep = os.path.join(d, "report")
    check(f"sweep report: wrote {rep}/{{report.md,report.json,points.csv,trials.csv,rungs.csv,"
          f"metrics.csv}}" in out, f"sweep report: {out[-500:]!r}")
    for f in ("report.md", "report.json", "points.csv", "trials.csv", "rungs.csv", "metrics.csv"):
        check(os.path.isfile(os.path.join(rep, f)), f"the report lacks {f}")
    if figures:
        for f in ("metric_vs_reward_arrive.png", "metric_vs_reward_collision.png",
                  "heatmap_reward_arrive__reward_collision.png", "curves_top5.png", "rungs.png"):
            check(f"sweep report: wrote {rep}/{f}" in out, f"sweep report: no {f}: {out[-800:]!r}")
            with open(os.path.join(rep, f), "rb") as png:
                check(png.read(8) == b"\x89PNG\r\n\x1a\n", f"{f} is not a PNG")
    j = json.load(open(os.path.join(rep, "report.json")))
    check(j["metric"] == "eval.success_rate" and j["goal"] == "max" and
          j["tiebreak"] == "eval.mean_steps" and
          j["params"] == ["reward.arrive", "reward.collision"] and j["halving"] is True and
          j["rung_budgets"] == [budget // 2, budget], f"report.json {j}")
    md = open(os.path.join(rep, "report.md")).read()
    check("Trials: 4 done; 4 pruned;" in md, f"report.md: {md[:600]}")
    # trials.csv: 8 trials, done at rung 1 or pruned at rung 0; each a run folder.
    th, trials = read_csv_dicts(os.path.join(rep, "trials.csv"))
    check(th[:5] == ["trial", "point", "seed", "reward.arrive", "reward.collision"] and
          th[5:11] == ["status", "rung", "env_steps", "metric", "tiebreak", "folder"],
          f"trials.csv header {th}")
    check([int(t["trial"]) for t in trials] == list(range(1, 9)), "trials.csv: the trials")
    for t in trials:
        check((t["status"], t["rung"], int(t["env_steps"])) in
              (("done", "1", r1), ("pruned", "0", r0)), f"trials.csv: {t}")
        check(statuses[int(t["trial"])] == t["status"], f"trial {t['trial']}: store and CSV")
        check(t["folder"] == f"trials/{t['trial']}", f"folder {t['folder']}")
        run_dir = os.path.join(d, t["folder"])
        for f in ("config.yaml", "checkpoint/checkpoint.json", "updates.csv"):
            check(os.path.isfile(os.path.join(run_dir, f)), f"{run_dir} lacks {f}")
        ck = json.load(open(os.path.join(run_dir, "checkpoint", "checkpoint.json")))
        check(ck["env_steps"] == int(t["env_steps"]), f"{run_dir}: checkpoint at {ck['env_steps']}")
        if t["status"] == "done":
            e = json.load(open(os.path.join(run_dir, "eval.json")))
            check_eval(e, 20 if SANITIZED else 50, "tb3_4x4_simple")
            check(abs(e["success_rate"] - float(t["metric"])) < 1e-5, f"trial {t['trial']}: "
                  f"eval.json success_rate {e['success_rate']}, metric {t['metric']}")
        cfg = flat_yaml(open(os.path.join(run_dir, "config.yaml")).read())
        check(cfg["train.steps"] == str(budget) and cfg["run.seed"] == t["seed"] and
              float(cfg["reward.arrive"]) == float(t["reward.arrive"]) and
              float(cfg["reward.collision"]) == float(t["reward.collision"]) and
              cfg["train.eval_episodes"] == str(20 if SANITIZED else 50),
              f"{run_dir}/config.yaml: {[(k, cfg.get(k)) for k in ('train.steps', 'run.seed')]}")
    out, _ = run(["eval", "--checkpoint", os.path.join(d, "trials", "1"), "--episodes", 5])
    check_eval(json.loads(out), 5, "tb3_4x4_simple")
    # points.csv: ranked, best first.
    ph, points = read_csv_dicts(os.path.join(rep, "points.csv"))
    check(ph == ["rank", "point", "reward.arrive", "reward.collision", "rung", "seeds", "mean",
                 "std", "iqm", "ci_low", "ci_high", "tiebreak_mean", "status"],
          f"points.csv header {ph}")
    check([p["rank"] for p in points] == ["1", "2", "3", "4"], "points.csv: ranks")
    check([p["status"] for p in points] == ["finalist"] * 2 + ["pruned"] * 2 and
          [p["rung"] for p in points] == ["1", "1", "0", "0"], f"points.csv: {points}")
    for a, b in zip(points, points[1:]):
        if a["rung"] == b["rung"]:
            check(float(a["mean"]) >= float(b["mean"]), f"points.csv: rank {a['rank']} mean "
                  f"{a['mean']} below rank {b['rank']}'s {b['mean']}")
            if a["mean"] == b["mean"]:
                check(float(a["tiebreak_mean"]) <= float(b["tiebreak_mean"]),
                      f"points.csv: a tie broken the wrong way: {a} {b}")
    rh, rungs = read_csv_dicts(os.path.join(rep, "rungs.csv"))
    for p in points:
        vals = [float(r["metric"]) for r in rungs if r["point"] == p["point"]
                and r["rung"] == p["rung"]]
        check(p["seeds"] == "2" and len(vals) == 2, f"point {p['point']}: {p['seeds']} seeds")
        mean = sum(vals) / 2
        check(abs(float(p["mean"]) - mean) <= 1e-5 * max(1, abs(mean)), f"point {p['point']}: "
              f"mean {p['mean']}, its trials' {vals}")
        check(float(p["ci_low"]) <= float(p["iqm"]) <= float(p["ci_high"]), f"CI of {p}")
        for t in trials:
            if t["point"] == p["point"]:
                check(t["status"] == ("done" if p["status"] == "finalist" else "pruned"),
                      f"trial {t['trial']} {t['status']}, its point {p['status']}")
    # The halving kept floor(4 / 2) = 2 points: the 2 best at rung 0 (mean over the seeds, then
    # the tiebreak's mean, lower first, then the point's id).
    at0 = {}
    for r in rungs:
        if r["rung"] == "0":
            at0.setdefault(int(r["point"]), []).append((float(r["metric"]), float(r["tiebreak"])))
    check(sorted(len(v) for v in at0.values()) == [2] * 4, f"rungs.csv at rung 0: {at0}")
    order = sorted(at0, key=lambda p: (-sum(m for m, _ in at0[p]) / 2,
                                       sum(t for _, t in at0[p]) / 2, p))
    kept = {int(p["point"]) for p in points if p["status"] == "finalist"}
    check(kept == set(order[:2]), f"halving kept the points {kept}; the best 2 at rung 0 are "
          f"{order[:2]} ({at0})")
    for r in rungs:
        want = "final" if r["rung"] == "1" else "promoted" if int(r["point"]) in kept else "pruned"
        check(r["decision"] == want, f"rungs.csv: {r}")
    # metrics.csv: each trial's learning curve, one updates row per rollout.
    _, metrics = read_csv_dicts(os.path.join(rep, "metrics.csv"))
    for t in trials:
        steps = sorted(int(m["env_steps"]) for m in metrics
                       if m["trial"] == t["trial"] and m["name"] == "updates.success_rate")
        check(steps == list(range(ROLLOUT, int(t["env_steps"]) + 1, ROLLOUT)),
              f"metrics.csv: trial {t['trial']}: updates rows at {steps}")
    # sweep status: the counts.
    out, _ = run(["sweep", "status", d])
    lines = out.splitlines()
    check(lines[0] == f"sweep {d} (spec {spec}, metric eval.success_rate)", f"status: {lines[0]!r}")
    check(lines[1].startswith("4/8 done, 0 running, 0 queued, 4 pruned | best: "), out)
    # The same command again: nothing to run, the same trials.
    out, _ = run(cmd)
    check("sweep: resuming: 4 done, 4 pruned, 0 failed; 0 were running and resume from their "
          "checkpoints" in out, f"second run: {out}")
    check(worker_lines(out) == [], f"the second run ran trials:\n{out}")
    again = sweep_report(d, "--out", path("report2"))
    check(open(os.path.join(path("report2"), "trials.csv")).read() ==
          open(os.path.join(rep, "trials.csv")).read(), "the second run changed trials.csv")
    check(again["points"] == (ph, points), "the second run changed points.csv")


@case
def sweep_bad_specs():
    """Specs that must fail before anything is written, each with a message naming the file,
    the line and the key or value; store files that are not a sweep's; a changed spec."""
    problems = []

    def bad(name, body, line, *needles, head=None):
        """A spec whose line `line` (None: no line to name) is wrong."""
        f = write_spec(name + ".yaml", (head if head is not None else
                                         "base: tb3_4x4_simple_ppo_mlp_fast\nbudget: 8192\n"
                                         "metric: eval.success_rate\n") + body)
        d = path(name)
        try:
            error_of(["sweep", f, "--out", d, "--quiet"],
                     f"{f}:{line}: " if line else f"{f}: ", *needles)
            check(not os.path.exists(os.path.join(d, "sweep.sqlite")), f"{name}: sweep.sqlite "
                  "written for a bad spec")
        except Failure as e:
            problems.append(str(e))

    bad("top", "params: {reward.arrive: [80]}\ncolour: red\n", 5, "unknown key 'colour'")
    bad("twice", "params: {reward.arrive: [80]}\nbudget: 100\n", 5, "'budget' is given twice")
    bad("unknown_param", "params:\n  reward.arrive: [80]\n  reward.nope: [1, 2]\n", 6,
        "unknown config key 'reward.nope'")
    bad("unknown_set", "set: {sensor.nope: 1}\nparams: {reward.arrive: [80]}\n", 4,
        "unknown config key 'sensor.nope'")
    bad("reserved_set", "set: {train.steps: 5}\nparams: {reward.arrive: [80]}\n", 4,
        "train.steps: set by the sweep")
    bad("reserved_param", "params:\n  run.seed: [1, 2]\n", 5, "run.seed: set by the sweep")
    bad("reserved_threads", "set: {run.threads: 4}\nparams: {reward.arrive: [80]}\n", 4,
        "run.threads: set by the sweep", "--threads-per-run")
    bad("swept_and_set", "set: {reward.arrive: 5}\nparams: {reward.arrive: [80]}\n", 5,
        "reward.arrive: both swept and fixed")
    bad("range_equal", "params: {reward.arrive: {min: 5, max: 5, num: 2}}\n", 4,
        "params.reward.arrive: min (5) must be below max (5)")
    bad("range_reversed", "params:\n  reward.arrive: {min: 50, max: 5, num: 2}\n", 5,
        "params.reward.arrive: min (50) must be below max (5)")
    bad("log_zero", "params: {ppo.lr_actor: {min: 0, max: 0.01, log: true, num: 3}}\n", 4,
        "params.ppo.lr_actor: a log range needs min > 0 (min is 0)")
    bad("log_negative", "params: {reward.arrive: {min: -5, max: 5, log: true, num: 3}}\n", 4,
        "params.reward.arrive: a log range needs min > 0 (min is -5)")
    bad("no_num", "params: {reward.arrive: {min: 5, max: 50}}\n", 4,
        "params.reward.arrive: a range in a grid search needs num:")
    bad("range_text", "params: {reward.arrive: {min: abc, max: 50, num: 2}}\n", 4,
        "params.reward.arrive.min: 'abc' is not a finite number")
    bad("range_outside", "params: {sensor.n_rays: {min: 0, max: 10, num: 2}}\n", 4,
        "params.sensor.n_rays: [0, 10] leaves the key's allowed range", "[1, 2048]")
    bad("range_of_text_key", "params: {robot.drive: {min: 0, max: 1, num: 2}}\n", 4,
        "params.robot.drive: a range needs a numeric key")
    # A missing key has no line of its own: the file and the key.
    bad("random_no_n", "search: random\nparams: {reward.arrive: {min: 5, max: 50}}\n", None,
        "search: random needs n:")
    bad("grid_n", "n: 5\nparams: {reward.arrive: [80]}\n", 4, "n: the number of points is for")
    bad("no_budget", "params: {reward.arrive: [80]}\n", None, "missing key 'budget'",
        head="base: tb3_4x4_simple_ppo_mlp_fast\nmetric: eval.success_rate\n")
    # Values the key's own check refuses (`batchnav config --describe` gives the ranges): found
    # when the spec is loaded, before anything is written, at the value's line.
    bad("value_text", "params:\n  reward.collision: [-100]\n  reward.arrive: [80, \"abc\"]\n", 6,
        "reward.arrive", "'abc'")
    bad("value_outside", "params:\n  reward.arrive: [80, 2000000]\n", 5, "reward.arrive",
        "'2000000'", "[-1000000, 1000000]")
    bad("value_int", "params:\n  sensor.n_rays: [10, 0]\n", 5, "sensor.n_rays", "'0'",
        "[1, 2048]")
    bad("set_value", "set:\n  reward.arrive: abc\nparams: {reward.collision: [-100]}\n", 5,
        "reward.arrive", "'abc'")
    bad("metric", "params: {reward.arrive: [80]}\n", 3, "metric: unknown metric 'eval.nope'",
        "eval.success_rate", head="base: tb3_4x4_simple_ppo_mlp_fast\nbudget: 8192\n"
        "metric: eval.nope\n")
    bad("tiebreak", "params: {reward.arrive: [80]}\ntiebreak: updates.nope\n", 5,
        "tiebreak: unknown metric 'updates.nope'")
    bad("yaml", "params: {reward.arrive: [80}\n", 4, "not valid YAML")
    bad("base", "params: {reward.arrive: [80]}\n", 1,
        "base: 'nope_preset' is neither a training preset nor a config file",
        "tb3_4x4_simple_ppo_mlp_fast", head="base: nope_preset\nbudget: 8192\n"
        "metric: eval.success_rate\n")
    bad("halving", "params: {reward.arrive: [80]}\nhalving: {eta: 3, min_budget: 5000}\n", 5,
        "halving.min_budget: 5000 leaves a single rung")
    try:
        error_of(["sweep", "--out", path("x")], "give SPEC.yaml --out DIR")
        error_of(["sweep", flat_sweep("no_out.yaml")], "--out DIR is required")
    except Failure as e:
        problems.append(str(e))
    # The rest runs whatever failed above; the case fails at its end with every problem found.
    for part in (_sweep_changed_spec, _sweep_not_a_store):
        try:
            part()
        except Failure as e:
            problems.append(str(e))
    check(not problems, "\n".join(problems))


def _sweep_changed_spec():
    """A sweep folder holding another spec's sweep: refused, --extend named; with --extend, the
    new point added and run; the store kept for _sweep_not_a_store."""
    d = path("changed")
    one = flat_sweep("one.yaml")
    run(["sweep", one, "--out", d, "--quiet"])
    two = flat_sweep("two.yaml", "[80, 90]")
    before = open(os.path.join(d, "sweep.sqlite"), "rb").read()
    error_of(["sweep", two, "--out", d], f"{d} holds a sweep of another spec", "--extend")
    check(open(os.path.join(d, "sweep.sqlite"), "rb").read() == before,
          "a refused spec changed the store")
    out, _ = run(["sweep", two, "--out", d, "--extend", "--progress", 0])
    check("sweep: --extend: 1 new points" in out, out)
    check(worker_lines(out)[0][1:3] == ("2", "reward.arrive=90"), out)
    # The same spec text whose base config file changed (as a build with other config keys
    # resolves it otherwise): refused with a message that says so.
    base, _ = run(["train", "--preset", "tb3_4x4_simple_ppo_mlp_fast", "--print-config"])
    with open(path("base.yaml"), "w") as f:
        f.write(base)
    spec = write_spec("filebase.yaml", f"base: {path('base.yaml')}\nset: {SWEEP_SET}\n"
                      f"budget: {ROLLOUT}\nseeds: [1]\nmetric: eval.success_rate\n")
    fd = path("filebase")
    run(["sweep", spec, "--out", fd, "--quiet"])
    with open(path("base.yaml"), "w") as f:
        f.write(base.replace("collision: -100", "collision: -90"))
    error_of(["sweep", spec, "--out", fd], "holds a sweep of the same spec text",
             "resolves to another training config")
    out, _ = run(["sweep", "status", d])
    check(out.splitlines()[1].startswith("2/2 done, 0 running, 0 queued"), out)
    # --extend changes only the points.
    error_of(["sweep", tiny_sweep("halving.yaml")[0], "--out", d, "--extend"],
             "--extend adds points to a sweep without halving")


def _sweep_not_a_store():
    """sweep.sqlite that is not a sweep store: an SQLite file of another program, garbage bytes,
    a store with garbage pages; each named, none written to. A folder without a sweep."""
    import sqlite3
    one = flat_sweep("one.yaml")
    foreign = path("foreign")
    os.makedirs(foreign)
    con = sqlite3.connect(os.path.join(foreign, "sweep.sqlite"))
    con.execute("CREATE TABLE notes(text)")
    con.execute("INSERT INTO notes VALUES ('mine')")
    con.commit()
    con.close()
    garbage = path("garbage")
    os.makedirs(garbage)
    with open(os.path.join(garbage, "sweep.sqlite"), "wb") as f:
        f.write(bytes((i * 37 + 11) % 256 for i in range(20000)))
    broken = path("broken")
    os.makedirs(broken)
    store = os.path.join(path("changed"), "sweep.sqlite")
    check(os.path.isfile(store), f"no {store} (_sweep_changed_spec's) to break")
    shutil.copy(store, os.path.join(broken, "sweep.sqlite"))
    with open(os.path.join(broken, "sweep.sqlite"), "r+b") as f:
        f.seek(4096)  # the pages after the first (the header, which stays valid)
        f.write(bytes((i * 53 + 7) % 256 for i in range(3 * 4096)))
    for folder, needle in ((foreign, "an SQLite file that is not a batchnav sweep store"),
                           (garbage, "not a readable SQLite file"),
                           (broken, "the sweep store is corrupted")):
        store = os.path.join(folder, "sweep.sqlite")
        content = open(store, "rb").read()
        for args in (["sweep", one, "--out", folder], ["sweep", "status", folder],
                     ["sweep", "report", folder, "--no-figures"]):
            error_of(args, f"{store}: {needle}")
        check(open(store, "rb").read() == content, f"{store} was written to")
        check(not os.path.exists(os.path.join(folder, "trials")), f"{folder}: trials/ made")
    # No sweep in the folder (or no folder).
    os.makedirs(path("empty"))
    for folder in (path("empty"), path("nothing")):
        error_of(["sweep", "status", folder], f"{folder}/sweep.sqlite: no sweep store here")
        error_of(["sweep", "report", folder], f"{folder}/sweep.sqlite: no sweep store here")
    check(os.listdir(path("empty")) == [] and not os.path.exists(path("nothing")),
          "sweep status or report wrote into a folder without a sweep")


@case
def sweep_lock():
    """A second sweep into a folder in use is refused naming the first's PID; `sweep status`
    reads the store meanwhile; SIGINT stops the first with its trials requeued (exit status
    130) and the same command again finishes the sweep, each trial's rungs run once."""
    spec, _ = tiny_sweep("tiny.yaml")
    d = path("sw")
    cmd = [ARGS.batchnav, "sweep", spec, "--out", d, "--workers", "2", "--progress", "0"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=ARGS.work)
    try:
        t0 = time.monotonic()
        while not os.path.exists(os.path.join(d, "sweep.sqlite")):
            if p.poll() is not None:  # (not check(): its message would wait for the end)
                raise Failure(f"the sweep ended: exit status {p.returncode}: {p.stderr.read()}")
            check(time.monotonic() - t0 < 120, "no sweep.sqlite after 2 minutes")
            time.sleep(0.02)
        t0 = time.monotonic()
        error_of(cmd[1:], f"{d} is in use by process {p.pid} (a sweep)")
        check(time.monotonic() - t0 < 30, f"the second sweep took {time.monotonic() - t0:.0f} s "
              "to give up")
        out, _ = run(["sweep", "status", d])
        check(re.search(r"^  running: trial [12] \(", out, re.M), f"status while running: {out}")
    finally:
        p.send_signal(signal.SIGINT)
        first, err = p.communicate(timeout=300)
    check(p.returncode == 130, f"SIGINT: exit status {p.returncode}\n{first}{err}")
    check("sweep: SIGINT: stopping the running trials with checkpoints" in first, first)
    check(first.splitlines()[-1] == "sweep: stopped by SIGINT; run the same command again to "
          "resume", first)
    out, _ = run(["sweep", "status", d])
    check(re.search(r"^\d/8 done, 0 running, [1-8] queued", out.splitlines()[1]),
          f"status after SIGINT: {out}")
    second, _ = run(cmd[1:])
    check(re.search(r"^sweep: resuming: \d done, \d pruned, 0 failed; 0 were running", second,
                    re.M), second)
    # Each (trial, rung) finished once over the two runs, as the store says.
    units = [(int(t), int(r)) for _, t, _, _, r, _, _ in worker_lines(first + second)]
    check(len(units) == len(set(units)), f"a rung run twice: {sorted(units)}")
    rep = sweep_report(d)
    _, trials = rep["trials"]
    check(sorted(int(t["trial"]) for t in trials) == list(range(1, 9)), "trials.csv: trials")
    check(all(t["status"] in ("done", "pruned") for t in trials), f"trials.csv: {trials}")
    want = sorted((int(t["trial"]), r) for t in trials for r in range(int(t["rung"]) + 1))
    check(sorted(units) == want, f"rungs finished {sorted(units)}, the store's {want}")
    got = sorted((int(r["trial"]), int(r["rung"])) for r in rep["rungs"][1])
    check(got == want, f"rungs.csv has {got}")


@case
def sweep_failed_trial():
    """A trial that fails (its folder is a file) is marked failed with its message; the others
    run; exit status 3; `sweep status` and the report show it."""
    spec = flat_sweep("four.yaml", "[80, 120, 160, 200]")
    d = path("sw")
    os.makedirs(os.path.join(d, "trials"))
    with open(os.path.join(d, "trials", "3"), "w") as f:
        f.write("not a folder\n")
    why = f"{d}/trials/3: exists and is not a folder"
    cmd = ["sweep", spec, "--out", d, "--workers", 2, "--progress", 0]
    out, _ = run(cmd, rc=3)
    failed = [l for l in worker_lines(out) if l[6] is not None]
    check(len(failed) == 1 and failed[0][1:4] == ("3", "reward.arrive=160", "1") and
          why in failed[0][6], f"the failed trial's line: {out}")
    check(len(worker_lines(out)) == 4, out)
    check(out.splitlines()[-2].startswith("sweep: 3/4 done, 0 running, 0 queued, 1 failed"), out)
    out, _ = run(["sweep", "status", d])
    check(out.splitlines()[1].startswith("3/4 done, 0 running, 0 queued, 1 failed"), out)
    check(f"  failed: trial 3 (reward.arrive=160, seed 1): {why}" in out, out)
    rep = sweep_report(d)
    _, trials = rep["trials"]
    for t in trials:
        if t["trial"] == "3":
            check(t["status"] == "failed" and why in t["message"], f"trials.csv: {t}")
        else:
            check(t["status"] == "done" and t["message"] == "" and
                  int(t["env_steps"]) == ROLLOUT, f"trials.csv: {t}")
    _, points = rep["points"]
    check([p["status"] for p in points] == ["finalist"] * 3 + ["failed"] and
          points[-1]["point"] == "3" and points[-1]["seeds"] == "0", f"points.csv: {points}")
    md = open(os.path.join(d, "report", "report.md")).read()
    check(f"- trial 3 (reward.arrive=160, seed 1): {why}" in md, md)
    # Run again, the cause still there: nothing runs, the same exit status.
    out, _ = run(cmd, rc=3)
    check("resuming: 3 done, 0 pruned, 1 failed" in out and worker_lines(out) == [], out)


@case
def sweep_kill9():
    """scripts/sweep_kill_test: the tiny sweep killed with SIGKILL 3 times and resumed gives the
    uninterrupted sweep's results."""
    script = os.path.join(SOURCE, "scripts", "sweep_kill_test")
    spec, _ = tiny_sweep("tiny.yaml")
    out, err = run([script, "--batchnav", ARGS.batchnav, "--spec", spec, "--work", path("kill"),
                    "--kills", 3, "--seed", 1, "--workers", 2], prog=sys.executable)
    check(len(re.findall(r"^sweep_kill_test: kill \d/3 at .*: SIGKILL; store: ", out, re.M)) == 3,
          out)
    check(re.search(r"^sweep_kill_test: passed: 3 kills", out, re.M), out + err)


@case
def repro_kill9():
    """scripts/sweep_kill_test --repro: a tiny study of two experiments (both at once on 2
    workers) killed with SIGKILL 3 times and resumed: every experiment's runs, curves and
    folders, and the study's table, those of the uninterrupted study."""
    script = os.path.join(SOURCE, "scripts", "sweep_kill_test")
    study = ("seed001 --fast --only 4x4_simple_ppo_mlp 4x4_simple_ppo_res --budget 8192 "
             "--seeds 2")
    out, err = run([script, "--batchnav", ARGS.batchnav, "--repro", study, "--work",
                    path("kill"), "--kills", 3, "--seed", 3, "--workers", 2], prog=sys.executable)
    check(len(re.findall(r"^sweep_kill_test: kill \d/3 at .*: SIGKILL; store: fast/", out,
                         re.M)) == 3, out)
    check(re.search(r"^sweep_kill_test: passed: 3 kills", out, re.M), out + err)


def store_rows(d, sql):
    import sqlite3
    db = sqlite3.connect(f"file:{os.path.join(d, 'sweep.sqlite')}?mode=ro", uri=True)
    try:
        return db.execute(sql).fetchall()
    finally:
        db.close()


# What two sweeps must have stored alike, bit for bit: trials, learning curves, evaluations.
STORE_QUERIES = (
    "SELECT id, point, seed, status, rung, env_steps, metric, tiebreak FROM trials ORDER BY id",
    "SELECT trial, env_steps, name, value FROM metrics ORDER BY trial, env_steps, name",
    "SELECT trial, rung, name, value FROM evals ORDER BY trial, rung, name")


def mpi_launcher():
    """mpirun and the environment it runs in here."""
    mpirun = shutil.which("mpirun")
    check(mpirun, "mpirun is missing (scripts/setup installs openmpi-bin)")
    # As root, in a container: OpenMPI's own switches (no CMA single-copy between the ranks).
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_btl_vader_single_copy_mechanism="none",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    if os.environ.get("BATCHNAV_SANITIZED"):
        # OpenMPI's components (dlopen'ed and closed again at MPI_Finalize) leave allocations
        # that LeakSanitizer reports from "<unknown module>", which no suppression can name:
        # under mpirun the sanitizer build checks memory errors and undefined behaviour, not
        # leaks (the local sweeps of the other cases keep the leak check).
        opts = [o for o in env.get("ASAN_OPTIONS", "").split(":") if o and
                not o.startswith("detect_leaks=")]
        env["ASAN_OPTIONS"] = ":".join(opts + ["detect_leaks=0"])
    return mpirun, env


@case
def sweep_mpi():
    """mpirun -n 2 and -n 3: rank 0 hands out the trials, the other ranks run them; every trial's
    rungs, metric and learning curve are those of the 2-worker local sweep, bit for bit."""
    mpirun, env = mpi_launcher()
    spec, _ = tiny_sweep("tiny.yaml")
    run(["sweep", spec, "--out", path("local"), "--workers", 2, "--progress", 0])
    want = [store_rows(path("local"), q) for q in STORE_QUERIES]
    check(all(want), "the local sweep stored nothing")
    for ranks in (2, 3):
        d = path(f"mpi{ranks}")
        out, err = run(["-n", ranks, ARGS.batchnav, "sweep", spec, "--out", d, "--progress", 0],
                       prog=mpirun, env=env)
        check(f"and {ranks - 1} more ranks" in out, out)
        check(re.search(r"^sweep: rank 1 \(.+\): trial \d+ ", out, re.M), out)
        got = [store_rows(d, q) for q in STORE_QUERIES]
        for name, w, g in zip(("trials", "learning curves", "evaluations"), want, got):
            check(w == g, f"{ranks} ranks: the {name} differ from the local sweep's:\n"
                          f"{[x for x in g if x not in w][:5]}\nvs\n{[x for x in w if x not in g][:5]}")
        workers = {r[0] for r in store_rows(d, "SELECT worker FROM trials")}
        check(any(w.startswith("rank ") for w in workers), f"no trial ran on another rank: {workers}")
    # An error on rank 0 alone (its folder is locked by another sweep) ends the job with the
    # message: the other ranks do not wait for it forever.
    busy = path("busy")
    first = subprocess.Popen([ARGS.batchnav, "sweep", spec, "--out", busy, "--progress", "0"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ARGS.work)
    try:
        deadline = time.time() + 120
        while not os.path.exists(os.path.join(busy, "sweep.sqlite")) and time.time() < deadline:
            time.sleep(0.05)
        p = subprocess.run([mpirun, "-n", "2", ARGS.batchnav, "sweep", spec, "--out", busy],
                           capture_output=True, text=True, timeout=120, env=env, cwd=ARGS.work)
        check(p.returncode != 0, f"mpirun on a locked folder: exit status 0\n{p.stdout}")
        check("rank 0: " in p.stderr and "is in use by process" in p.stderr, p.stderr[-2000:])
    finally:
        first.send_signal(signal.SIGINT)
        first.wait(timeout=300)


@case
def repro_study():
    """`repro --list`, its errors, a tiny run of one fast experiment (2 seeds, one rollout each):
    the table's row, a resume that runs nothing, another --seeds refused, `repro report`."""
    out, _ = run(["repro", "--list"])
    lines = out.splitlines()
    check([x.split(":")[0] for x in lines if not x.startswith(" ")] ==
          ["seed000", "seed001", "seed002"], out)
    check(sum(1 for x in lines if re.match(r"^  (8x8|4x4)_(simple|complex)_", x)) == 16, out)
    check(any(x.split()[0] == "8x8_simple_ddpg" and "band 12-13" in x for x in lines[1:]), out)
    error_of(["repro", "seed999", "--out", path("x")], "unknown study 'seed999' (known: seed000, seed001, seed002)")
    error_of(["repro", "seed001"], "--out DIR is required")
    error_of(["repro", "seed001", "--out", path("x"), "--only", "9x9"],
             "--only selects no experiment")
    error_of(["repro", "report", path("nothing")], "not a repro folder")
    check(not os.path.exists(path("x")), "a refused command created its folder")
    d = path("s1")
    cmd = ["repro", "seed001", "--out", d, "--fast", "--only", "4x4_simple_ppo_mlp", "--budget",
           "8192", "--seeds", "2", "--progress", "0", "--no-figures"]
    first, _ = run(cmd)
    check("repro: experiment 1/1: 4x4_simple_ppo_mlp: vanilla PPO (400-300 MLP) in "
          "tb3_4x4_simple, 8192 env steps x 2 seeds" in first, first)
    md = open(os.path.join(d, "report", "fast.md")).read()
    row = [x for x in md.splitlines() if x.startswith("| tb3_4x4_simple | vanilla PPO")]
    check(len(row) == 1, md)
    cells = [c.strip() for c in row[0].strip("|").split("|")]
    check(cells[2] == "-" and cells[4] == "n/a" and cells[7] == "2/2" and cells[8] == "8192"
          and cells[10] == "1", f"row: {cells}")
    # The collision column: the median of the runs' final evaluations' collision_rate.
    rates = [json.load(open(os.path.join(d, "fast", "4x4_simple_ppo_mlp", "trials", t,
                                         "eval.json")))["collision_rate"] for t in ("1", "2")]
    check(cells[6].startswith(f"{statistics.median(rates):.3f} ["), f"collision {cells[6]!r}")
    # Each run's reward is the median of its episodes.csv's avg_reward_per_step (< 1000 rows).
    rewards = []
    for t in ("1", "2"):
        _, rows = read_csv_dicts(os.path.join(d, "fast", "4x4_simple_ppo_mlp", "trials", t,
                                              "episodes.csv"))
        rewards.append(statistics.median(float(r["avg_reward_per_step"]) for r in rows))
    want = statistics.median(rewards)
    check(cells[3].startswith(f"{want:.2f} ["), f"reward cell {cells[3]!r}, want {want:.2f}")
    second, _ = run(cmd)
    check("sweep: resuming: 2 done, 0 pruned, 0 failed; 0 were running" in second, second)
    # The figures' per-episode sums (seed 002) are those of the table's (tests/test_repro.cpp):
    # each instance's segments summed up to its episode_end; a running episode not counted.
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "repro_plots", os.path.join(SOURCE, "scripts", "repro_plots.py"))
    plots = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plots)
    ep = path("episodes.csv")
    with open(ep, "w") as f:
        f.write("episode,env_steps,instance,length,return,avg_reward_per_step,outcome,stage,"
                "episode_end\n0,10,0,10,5,0.5,arrival,0,0\n1,12,1,12,4,0.33,timeout,0,1\n"
                "2,20,0,10,7,0.7,arrival,0,0\n3,25,0,5,-3,-0.6,collision,0,1\n"
                "4,30,0,5,2,0.4,arrival,0,0\n5,31,0,1,1,1,timeout,0,1\n"
                "6,40,0,9,6,0.66,arrival,0,0\n")
    check(plots.run_values(ep, "return", True) == [4, 9, 3], plots.run_values(ep, "return", True))
    check(plots.run_values(ep, "length", False) == [10, 12, 10, 5, 5, 1, 9], "length column")
    error_of(["repro", "seed002", "--out", path("y"), "--fast"], "study seed002 has no fast presets")
    error_of(cmd[:-5] + ["--seeds", "3", "--progress", "0", "--no-figures"],
             f"{d} holds study seed001 with 2 seeds and --budget 8192",
             "use another --out, or the same --seeds and --budget")
    rep, _ = run(["repro", "report", d, "--no-figures"])
    check(row[0] in rep, rep)
    if has_matplotlib() and subprocess.run(["python3", "-c", "import matplotlib"],
                                           capture_output=True).returncode == 0:
        run(["repro", "report", d])
        check(os.path.getsize(os.path.join(d, "report", "fast_tb3_4x4_simple.png")) > 1000,
              "no figure")


@case
def repro_parallel_mpi():
    """Two experiments at once (--workers 2: one sweep each), and the study under mpirun -n 2:
    every run's rungs, metric, curve and evaluation those of one worker, bit for bit; an error
    on rank 0 ends the MPI job with its message."""
    mpirun, env = mpi_launcher()
    only = ["4x4_simple_ppo_mlp", "4x4_simple_ppo_res"]
    cmd = ["repro", "seed001", "--fast", "--only", *only, "--budget", "8192", "--seeds", "2",
           "--progress", "0", "--no-figures"]
    run(cmd + ["--out", path("serial"), "--workers", "1"])
    out, _ = run(cmd + ["--out", path("lanes"), "--workers", "2"])
    check("repro: 2 experiments on 2 workers: 2 at a time" in out, out)
    check(re.search(r"^sweep 4x4_simple_ppo_res: worker 0: trial 1 ", out, re.M), out)
    out, _ = run(["-n", 2, ARGS.batchnav] + cmd + ["--out", path("mpi")], prog=mpirun, env=env)
    check("and 1 more ranks" in out and re.search(r"^sweep: rank 1 \(.+\): trial \d+ ", out, re.M),
          out)
    for e in only:
        want = [store_rows(os.path.join(path("serial"), "fast", e), q) for q in STORE_QUERIES]
        check(all(want), f"{e}: the serial study stored nothing")
        for d in ("lanes", "mpi"):
            got = [store_rows(os.path.join(path(d), "fast", e), q) for q in STORE_QUERIES]
            check(got == want, f"{d}: {e}'s trials, curves or evaluations differ from the "
                               f"serial study's:\n{got}\nvs\n{want}")
    tables = []
    for d in ("serial", "lanes", "mpi"):
        _, rows = read_csv_dicts(os.path.join(path(d), "report", "fast.csv"))
        tables.append([{k: v for k, v in r.items() if k != "wall_s_median"} for r in rows])
    check(tables[0] == tables[1] == tables[2] and
          sum(r["runs_done"] == "2" for r in tables[0]) == 2, f"the tables differ: {tables}")
    # Rank 0 refuses the folder (another --seeds): the job ends with the message, no rank waits.
    p = subprocess.run([mpirun, "-n", "2", ARGS.batchnav] + cmd[:-5] +
                       ["--seeds", "3", "--out", path("mpi")], capture_output=True, text=True,
                       timeout=120, env=env, cwd=ARGS.work)
    check(p.returncode != 0, f"mpirun on another study's folder: exit status 0\n{p.stdout}")
    check("rank 0: " in p.stderr and "holds study seed001 with 2 seeds" in p.stderr,
          p.stderr[-2000:])


@case
def worlds_maps():
    """`worlds --export` writes a map_server map that `map.file=` reads back into any command;
    `worlds --info` reports the merged boxes; bad map files are errors naming the file."""
    out, _ = run(["worlds", "--export", "tb3_8x8_complex", "maps", "--resolution", "0.05"])
    check("maps/tb3_8x8_complex.yaml" in out and "168 x 168 cells" in out, out)
    yaml_text = open(path("maps/tb3_8x8_complex.yaml")).read()
    for line in ("image: tb3_8x8_complex.pgm", "resolution: 0.05", "mode: trinary", "negate: 0"):
        check(line in yaml_text, f"{line!r} not in\n{yaml_text}")
    data = open(path("maps/tb3_8x8_complex.pgm"), "rb").read()
    header = re.match(rb"P5\s+(?:#[^\n]*\n\s*)*(\d+)\s+(\d+)\s+(\d+)\s", data)
    check(header and header.group(1) == b"168" and header.group(3) == b"255", data[:40])
    pixels = data[header.end():]
    check(len(pixels) == 168 * 168 and set(pixels) == {0, 254}, f"{len(pixels)} {set(pixels)}")
    # Top-left first: a free margin of two cells, the walls from the third (the room's outer
    # corner is a notch: its walls end at +-4 m, 0.1 m short of the corner), the centre free.
    check(pixels[84 * 168 + 84] == 254 and pixels[4 * 168 + 4] == 0 and pixels[2 * 168 + 2] == 254
          and pixels[2 * 168 + 4] == 0, "centre / corner pixels")
    # Read back: any command takes map.file; re-export writes the same grid.
    out, _ = run(["worlds", "--info", "map.file=maps/tb3_8x8_complex.yaml"])
    check("168 x 168 cells of 0.05 m" in out and "merged into" in out, out)
    boxes = int(re.search(r"merged into (\d+) boxes", out).group(1))
    check(0 < boxes < 40, out)
    run(["rollout", "--world", "tb3_8x8_complex", "--steps", "20", "--envs", "4", "--out",
         "map_rollout.csv", "map.file=maps/tb3_8x8_complex.yaml"])
    check(os.path.getsize(path("map_rollout.csv")) > 0, "rollout wrote nothing")
    run(["worlds", "--export", "tb3_8x8_complex", "again", "map.file=maps/tb3_8x8_complex.yaml"])
    check(open(path("again/tb3_8x8_complex.pgm"), "rb").read() == data, "re-export differs")
    # A Gazebo world (SDF) of the same room: its models, and map_server export of it.
    sdf_world = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples",
                             "worlds", "tb3_8x8_complex.world")
    out, _ = run(["worlds", "--info", f"map.file={sdf_world}"])
    check("3 models, 8 boxes and 0 circles" in out and "plane (a floor) left out" in out, out)
    out, _ = run(["worlds", "--export", "tb3_8x8_complex", "from_sdf", f"map.file={sdf_world}"])
    check("168 x 168 cells" in out, out)
    check(open(path("from_sdf/tb3_8x8_complex.pgm"), "rb").read() == data, "SDF export differs")
    # Errors.
    error_of(["worlds", "--info", "map.file=maps/none.yaml"], "map.file", "maps/none.yaml")
    with open(path("maps/bad.yaml"), "w") as f:
        f.write("image: tb3_8x8_complex.pgm\nresolution: -1\norigin: [0, 0, 0]\n")
    error_of(["worlds", "--info", "map.file=maps/bad.yaml"], "maps/bad.yaml", "resolution = -1")
    error_of(["worlds", "--info", "map.file=maps/tb3_8x8_complex.yaml", "start.x=-4"],
             "start.x = -4", "overlaps an obstacle")
    _, err = run(["worlds", "--export", "tb3_8x8_complex"], rc=None)  # CLI11's usage error
    check("--export" in err and "2 required" in err, err)
    error_of(["worlds", "--export", "nowhere", "maps"], "unknown world")


@case
def plan_grid():
    """`plan`: A* and Dijkstra on the same pairs give the same lengths; the JSON holds every
    pair; a map file exported from the world gives the same pairs and about the same paths."""
    out, err = run(["plan", "--world", "tb3_8x8_complex", "--pairs", "12", "--seed", "4",
                    "--json", "plan.json"])
    check("| astar | 1.000 |" in out and "| dijkstra | 1.000 |" in out, out)
    j = json.load(open(path("plan.json")))
    check(j["world"] == "tb3_8x8_complex" and j["pairs"] == 12 and len(j["start_goal"]) == 12, j)
    a, d = j["planners"]["astar"]["results"], j["planners"]["dijkstra"]["results"]
    for ra, rd in zip(a, d):
        check(ra["found"] and abs(ra["length"] - rd["length"]) < 1e-6, (ra, rd))
        check(ra["smoothed_length"] <= ra["length"] + 1e-9, ra)
        check(ra["expanded"] <= rd["expanded"], (ra, rd))
    run(["worlds", "--export", "tb3_8x8_complex", "maps"])
    run(["plan", "--world", "tb3_8x8_complex", "--pairs", "12", "--seed", "4", "--planner", "astar",
         "--json", "plan_map.json", "map.file=maps/tb3_8x8_complex.yaml"])
    m = json.load(open(path("plan_map.json")))
    check(m["start_goal"] == j["start_goal"], "the pairs differ with the exported map")
    for rm, ra in zip(m["planners"]["astar"]["results"], a):
        # The exported walls cover whole cells: at most a cell thicker on each face.
        check(rm["found"] and abs(rm["length"] - ra["length"]) < 0.5, (rm, ra))
    # The other planners on the same pairs: never shorter than the grid's optimum by more than
    # what any-angle paths save (smoothed A* is within a few percent of it here).
    run(["plan", "--world", "tb3_4x4_complex", "--pairs", "4", "--seed", "4", "--json", "o.json",
         "--planner", "astar,qpso,ga,qlearning,rrtstar,prm", "--time-budget", "0.2"])
    o = json.load(open(path("o.json")))
    run(["plan", "--world", "tb3_4x4_complex", "--pairs", "2", "--planner", "astar,ga",
         "--render", path("paths.png")])
    check(read_png(path("paths.png"))[:2] == (800, 800), "plan --render: not an 800 x 800 PNG")
    ref = [r["smoothed_length"] for r in o["planners"]["astar"]["results"]]
    for name in ("qpso", "ga", "qlearning", "rrtstar", "prm"):
        rows = o["planners"][name]["results"]
        check(len(rows) == 4 and sum(r["found"] for r in rows) >= 2, (name, rows))
        for r, a in zip(rows, ref):
            if r["found"]:
                check(r["smoothed_length"] >= 0.9 * a and r["smoothed_length"] <= r["length"] + 1e-9,
                      (name, r, a))
            else:
                check(r["why"], (name, r))
    _, err = run(["plan", "--world", "tb3_8x8_complex", "--planner", "teleport"], rc=None)
    check("teleport" in err, err)
    error_of(["plan", "--world", "cleaning_park", "--resolution", "0.001", "target.count=0"],
             "--resolution", "grid cells", "coarser")
    _, err = run(["plan", "--world", "tb3_8x8_complex", "--pairs", "0"], rc=None)
    check("--pairs" in err, err)


@case
def plan_pairs_eval():
    """`eval --pairs-from` runs a policy on a plan's pairs (checked to be the same start and
    targets) and reports its path length over each planner's smoothed one."""
    run_dir = path("run")
    shutil.rmtree(run_dir, ignore_errors=True)
    run(["train", "--preset", "tb3_4x4_simple_ppo_mlp_fast", "--steps", 40000, "--out", run_dir,
         "--quiet", "train.eval_episodes=10"])
    run(["plan", "--world", "tb3_4x4_simple", "--pairs", "30", "--seed", "7", "--json", "p.json"])
    out, _ = run(["eval", "--checkpoint", run_dir, "--pairs-from", "p.json", "--json", "e.json"])
    e = json.loads(out)
    p = json.load(open(path("p.json")))
    check(e["episodes"] == 30 and len(e["pairs"]) == 30 and e["pairs_from"] == "p.json", e)
    arrived = [r for r in e["pairs"] if r["arrived"]]
    check(abs(len(arrived) / 30 - e["success_rate"]) < 1e-9, (len(arrived), e["success_rate"]))
    for name in ("astar", "dijkstra"):
        s = e["against_planners"][name]
        # Pairs whose target lies within the arrival radius of the start do not count.
        both = [r for r in arrived if name + "_to_arrival_circle" in r]
        check(s["pairs_both_solved"] == len(both) and len(both) >= len(arrived) - 5, (s, len(arrived)))
        if both:
            ratios = [r["path_length"] / r[name + "_to_arrival_circle"] for r in both]
            check(abs(statistics.median(ratios) - s["median_path_over_smoothed"]) < 1e-9, s)
            total = sum(r["path_length"] for r in both) / sum(r[name + "_to_arrival_circle"]
                                                             for r in both)
            check(abs(total - s["total_path_over_smoothed"]) < 1e-9, s)
            # A policy cannot beat the straight line to the arrival circle, which smoothed A*'s
            # path less the radius is close to in this empty room.
            check(min(ratios) > 0.9, ratios)
    # The same seed without --pairs-from meets the same targets; another world's pairs do not.
    run(["plan", "--world", "tb3_4x4_complex", "--pairs", "30", "--seed", "7", "--json", "q.json"])
    error_of(["eval", "--checkpoint", run_dir, "--pairs-from", "q.json"], "q.json",
             "planned in world tb3_4x4_complex", "same world and target keys")
    run(["plan", "--world", "tb3_4x4_simple", "--pairs", "30", "--seed", "7", "--json", "r.json",
         "target.x_max=1"])
    error_of(["eval", "--checkpoint", run_dir, "--pairs-from", "r.json"], "r.json", "pair 0 is",
             "same world and target keys")
    with open(path("bad.json"), "w") as f:
        f.write("{}")
    error_of(["eval", "--checkpoint", run_dir, "--pairs-from", "bad.json"], "bad.json", "no 'pairs'")


def main():
    global ARGS
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batchnav")
    ap.add_argument("--chunk-times")
    ap.add_argument("--work", help="a folder for the files the cases write (one per case)")
    ap.add_argument("--list", action="store_true", help="print the cases")
    ap.add_argument("case", nargs="?")
    ARGS = ap.parse_args()
    if ARGS.list:
        print("\n".join(CASES))
        return 0
    if ARGS.case not in CASES:
        print(f"unknown case {ARGS.case!r}; cases: {', '.join(CASES)}", file=sys.stderr)
        return 2
    ARGS.work = os.path.join(os.path.abspath(ARGS.work), ARGS.case)
    shutil.rmtree(ARGS.work, ignore_errors=True)
    os.makedirs(ARGS.work)
    try:
        CASES[ARGS.case]()
    except Failure as e:
        print(f"{ARGS.case}: FAILED: {e}", file=sys.stderr)
        return 1
    print(f"{ARGS.case}: passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
