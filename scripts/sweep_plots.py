#!/usr/bin/env python3
"""The figures of `batchnav sweep report DIR --out R`: python3 scripts/sweep_plots.py R

Reads, from the report folder R (written by the C++ side; CSV files have a header line):
  report.json  metric, goal (max|min), tiebreak, params (the swept keys), log_params, curve
               (the metrics.csv name drawn as learning curve), halving, rung_budgets
  points.csv   rank,point,<params>,rung,seeds,mean,std,iqm,ci_low,ci_high,tiebreak_mean,status
  trials.csv   trial,point,seed,<params>,status,rung,env_steps,metric,tiebreak,folder,worker,
               host,started,ended,message
  metrics.csv  trial,point,seed,env_steps,name,value (learning curves, long format)
  rungs.csv    trial,point,seed,rung,env_steps,metric,tiebreak,decision (read when halving)
Extra columns are ignored; a number may be empty or nan. A param whose values are not all
numbers is drawn as categories.

Writes into R (PNG, each saved as NAME.tmp.png and renamed):
  metric_vs_<key>.png         the metric against each swept key (dots in the name become _):
                              one dot per trial, the mean per value (or per quantile bin)
  heatmap_<key1>__<key2>.png  mean metric for every pair of keys (none with one key)
  curves_top5.png             learning curves of the 5 best points: mean over seeds, min-max band
  rungs.png                   (halving only) each trial's metric at each rung it finished
With successive halving the metric of the first two kinds is each trial's value at the first
rung (rungs.csv), the budget every trial reached. A figure without data is skipped with a
message; figures of these names left from an earlier report and not drawn now are removed.
Prints one line per figure written. Exit status 2 on a missing or malformed input file.
Needs numpy and matplotlib (Debian's python3-matplotlib): a python3 on PATH without them (e.g.
pyenv's) hands over to /usr/bin/python3, as scripts/plot does.
"""
import csv
import json
import math
import os
import re
import sys

STALE = re.compile(r"^(metric_vs_.+|heatmap_.+|curves_top5|rungs)(\.tmp)?\.png$")
MAX_GRID = 12  # a key with more distinct values than this is binned
BINS = 8


class InputError(Exception):
    pass


def read_report(folder):
    path = os.path.join(folder, "report.json")
    try:
        with open(path, encoding="utf-8") as f:
            rep = json.load(f)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except json.JSONDecodeError as e:
        raise InputError(f"{path}:{e.lineno}: not valid JSON: {e.msg}") from None
    if not isinstance(rep, dict):
        raise InputError(f"{path}: not a JSON object")
    rep.setdefault("log_params", [])
    rep.setdefault("tiebreak", None)
    checks = {"metric": lambda v: isinstance(v, str), "goal": lambda v: v in ("max", "min"),
              "params": lambda v: isinstance(v, list) and all(isinstance(k, str) for k in v),
              "log_params": lambda v: isinstance(v, list), "curve": lambda v: isinstance(v, str),
              "halving": lambda v: isinstance(v, bool),
              "rung_budgets": lambda v: isinstance(v, list) and all(
                  isinstance(b, (int, float)) and not isinstance(b, bool) for b in v)}
    for key, ok in checks.items():
        if key not in rep or not ok(rep[key]):
            raise InputError(f"{path}: {key!r} is missing or malformed: {rep.get(key)!r}")
    return rep


def number(text):
    text = text.strip()
    return float(text) if text else math.nan  # float() takes "nan"; ValueError otherwise


def read_csv(folder, name, columns, numeric):
    """Rows of R/name as dicts; needs `columns`; those of `numeric` it has become floats (empty:
    nan), so that a malformed number is reported even in a column that no figure uses."""
    path = os.path.join(folder, name)
    rows = []
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            header = [h.strip() for h in next(reader, [])]
            if not header:
                raise InputError(f"{path}:1: file is empty (no header line)")
            missing = [c for c in columns if c not in header]
            if missing:
                raise InputError(f"{path}:1: header lacks column(s) {', '.join(missing)}")
            for row in reader:
                if not "".join(row).strip():
                    continue
                if len(row) != len(header):
                    raise InputError(f"{path}:{reader.line_num}: {len(row)} fields, the header "
                                     f"has {len(header)}")
                rec = dict(zip(header, row), _line=reader.line_num)
                for c in (c for c in numeric if c in header):
                    try:
                        rec[c] = number(rec[c])
                    except ValueError:
                        raise InputError(f"{path}:{reader.line_num}: column {c}: not a number: "
                                         f"{rec[c]!r}") from None
                rows.append(rec)
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{path}: cannot read: {e}") from None
    return rows


def fmt(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def param_values(raws, is_log):
    """(values, categories, log): floats when every value is a number, else category indices."""
    try:
        vals = [float(r) for r in raws]
        if all(math.isfinite(v) for v in vals):
            return vals, None, is_log and all(v > 0 for v in vals)
    except ValueError:
        pass
    cats = sorted(set(raws))
    return [float(cats.index(r)) for r in raws], cats, False


def cells(np, raws):
    """Per sample, the index of its heatmap cell along one key; the cells' labels; binned?
    A key with many values gets about sqrt(values) quantile bins, at most BINS."""
    vals, cats, _ = param_values(raws, False)
    distinct = sorted(set(vals))
    if cats is not None or len(distinct) <= MAX_GRID:
        labels = cats if cats is not None else [fmt(v) for v in distinct]
        return [distinct.index(v) for v in vals], labels, False
    bins = min(BINS, round(math.sqrt(len(distinct))))
    edges = np.unique(np.quantile(vals, np.linspace(0, 1, bins + 1)))
    idx = np.clip(np.searchsorted(edges, vals, side="right") - 1, 0, len(edges) - 2)
    return list(idx), [f"[{fmt(a)}, {fmt(b)}]" for a, b in zip(edges[:-1], edges[1:])], True


class Report:
    def __init__(self, folder):
        self.folder, self.cfg = folder, read_report(folder)  # cfg: report.json
        self.written = set()
        params = self.cfg["params"]
        self.points = read_csv(folder, "points.csv", ["rank", "point", *params], [
            "rank", "rung", "seeds", "mean", "std", "iqm", "ci_low", "ci_high", "tiebreak_mean"])
        self.trials = read_csv(folder, "trials.csv", ["trial", "point", *params, "metric"],
                               ["rung", "env_steps", "metric", "tiebreak"])
        self.metrics = read_csv(folder, "metrics.csv", ["trial", "point", "env_steps", "name",
                                                        "value"], ["env_steps", "value"])
        self.rungs = read_csv(folder, "rungs.csv", [
            "trial", "point", "rung", "env_steps", "metric", "decision"],
            ["rung", "env_steps", "metric", "tiebreak"]) if self.cfg["halving"] else []
        self.points.sort(key=lambda p: (math.isnan(p["rank"]), p["rank"]))  # stable: file order
        self.colour = {p["point"]: f"C{i % 10}" for i, p in enumerate(self.points)}
        self.samples, self.note = self.metric_samples()

    def metric_samples(self):
        """[(trial row, metric)] with a finite metric, and what the metric is (for titles)."""
        metric, by_trial = self.cfg["metric"], {t["trial"]: t for t in self.trials}
        if not self.cfg["halving"]:
            return [(t, t["metric"]) for t in self.trials if math.isfinite(t["metric"])], metric
        done = [r for r in self.rungs if math.isfinite(r["metric"])]
        if not done:
            return [], metric
        first = min(r["rung"] for r in done)
        at = [r for r in done if r["rung"] == first]
        for r in at:
            if r["trial"] not in by_trial:
                raise InputError(f"{os.path.join(self.folder, 'rungs.csv')}:{r['_line']}: trial "
                                 f"{r['trial']!r} is not in trials.csv")
        return ([(by_trial[r["trial"]], r["metric"]) for r in at],
                f"{metric} at the first rung (rung {fmt(first)}, "
                f"~{median_steps(at):.0f} env steps)")

    def save(self, plt, fig, name):
        final = os.path.join(self.folder, name)
        tmp = final[:-len(".png")] + ".tmp.png"
        try:
            fig.savefig(tmp, dpi=110)
            os.replace(tmp, final)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        finally:
            plt.close(fig)
        self.written.add(name)
        print(f"sweep report: wrote {final}")

    def metric_vs(self, np, plt, key):
        raws = [t[key] for t, _ in self.samples]
        x, cats, log = param_values(raws, key in self.cfg["log_params"])
        x, y = np.array(x), np.array([m for _, m in self.samples])
        t = np.log10(x) if log else x  # jitter and bins in the axis' own scale
        distinct = np.unique(t)
        fig, ax = plt.subplots(figsize=(7, 4.5))
        if cats is not None or len(distinct) <= MAX_GRID:
            gap = np.diff(distinct).min() if len(distinct) > 1 else 1.0
            jit = t + np.random.default_rng(0).uniform(-0.08, 0.08, len(t)) * gap
            centres, means, what = distinct, [y[t == u].mean() for u in distinct], "mean per value"
        else:
            jit = t
            edges = np.unique(np.quantile(t, np.linspace(0, 1, BINS + 1)))
            idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(edges) - 2)
            used = np.unique(idx)
            centres = [t[idx == b].mean() for b in used]
            means, what = [y[idx == b].mean() for b in used], f"mean per quantile bin ({len(used)})"
        back = (lambda v: 10 ** np.asarray(v)) if log else np.asarray
        ax.scatter(back(jit), y, s=14, alpha=0.55, color="C0", label="trial (one per seed)")
        ax.plot(back(centres), means, "o" if cats else "-o", color="C3", lw=1.8, ms=5, label=what)
        if log:
            ax.set_xscale("log")
        if cats is not None:
            ax.set(xticks=range(len(cats)), xticklabels=cats, xlim=(-0.5, len(cats) - 0.5))
        ax.set(xlabel=key + (" (log scale)" if log else ""), ylabel=self.cfg["metric"])
        ax.set_title(f"{self.note} vs {key}\n({self.cfg['goal']} is better)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        self.save(plt, fig, f"metric_vs_{safe(key)}.png")

    def heatmap(self, np, plt, kx, ky):
        ix, xlabels, xbin = cells(np, [t[kx] for t, _ in self.samples])
        iy, ylabels, ybin = cells(np, [t[ky] for t, _ in self.samples])
        total, count = (np.zeros((len(ylabels), len(xlabels))) for _ in range(2))
        for a, b, (_, m) in zip(ix, iy, self.samples):
            total[b, a] += m
            count[b, a] += 1
        with np.errstate(invalid="ignore"):
            grid = total / count  # nan where no trial
        cmap = plt.get_cmap("viridis" if self.cfg["goal"] == "max" else "viridis_r")
        w, h = max(5.0, 0.8 * len(xlabels) + 3), max(4.0, 0.55 * len(ylabels) + 2.5)
        fig, ax = plt.subplots(figsize=(w, h))
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap)
        lo, hi = np.nanmin(grid), np.nanmax(grid)
        for (b, a), v in np.ndenumerate(grid):
            if math.isfinite(v):
                shade = cmap((v - lo) / (hi - lo) if hi > lo else 0.5)
                dark = 0.299 * shade[0] + 0.587 * shade[1] + 0.114 * shade[2] < 0.5
                ax.text(a, b, f"{v:.3g}", ha="center", va="center", fontsize=8,
                        color="white" if dark else "black")
        tilt = len(xlabels) * max(map(len, xlabels)) > 40  # labels that would overlap
        ax.set_xticks(range(len(xlabels)), xlabels, rotation=30 if tilt else 0,
                      ha="right" if tilt else "center")
        ax.set_yticks(range(len(ylabels)), ylabels)
        ax.set(xlabel=kx, ylabel=ky)
        fig.colorbar(im, ax=ax, label=f"mean {self.cfg['metric']} ({self.cfg['goal']} is better)")
        binned = " and ".join(k for k, b in ((kx, xbin), (ky, ybin)) if b)
        ax.set_title(f"{self.note}\nmean over the other keys and seeds"
                     + (f"; {binned} in quantile bins" if binned else ""), fontsize=10)
        fig.tight_layout()
        self.save(plt, fig, f"heatmap_{safe(kx)}__{safe(ky)}.png")

    def curves(self, np, plt):
        name, seeds = self.cfg["curve"], {}  # point -> trial -> {env_steps: value}
        for r in self.metrics:
            if r["name"] == name and math.isfinite(r["env_steps"]) and math.isfinite(r["value"]):
                run = seeds.setdefault(r["point"], {}).setdefault(r["trial"], {})
                run[r["env_steps"]] = r["value"]
        top = [p for p in self.points if p["point"] in seeds][:5]
        if not top:
            print(f"sweep report: no {name!r} rows in metrics.csv for the points; "
                  "no curves_top5.png")
            return
        params = self.cfg["params"]
        short = [k.rsplit(".", 1)[-1] for k in params]
        short = short if len(set(short)) == len(short) else params
        fig, ax = plt.subplots(figsize=(8, 5))
        for p in top:
            runs = [sorted(c.items()) for c in seeds[p["point"]].values()]
            grid = np.unique([s for run in runs for s, _ in run])
            if len(grid) > 400:
                grid = np.linspace(grid[0], grid[-1], 400)
            ys = np.full((len(runs), len(grid)), np.nan)
            for i, run in enumerate(runs):  # a seed counts where its curve covers the x
                xs, vs = np.array(run).T
                inside = (grid >= xs[0]) & (grid <= xs[-1])
                ys[i, inside] = np.interp(grid[inside], xs, vs)
            covered = ~np.isnan(ys).all(axis=0)  # a 400-point grid can fall between two seeds
            grid, ys = grid[covered], ys[:, covered]
            label = f"#{fmt(p['rank'])} " + ", ".join(f"{s}={p[k]}" for s, k in zip(short, params))
            c = self.colour[p["point"]]
            ax.plot(grid, np.nanmean(ys, axis=0), color=c, lw=1.6,
                    marker="o" if len(grid) == 1 else None,
                    label=f"{label} ({len(runs)} seed{'s' * (len(runs) > 1)})")
            if len(runs) > 1:
                ax.fill_between(grid, np.nanmin(ys, axis=0), np.nanmax(ys, axis=0), color=c,
                                alpha=0.15, lw=0)
        ax.set(xlabel="env steps", ylabel=name)
        ax.set_title(f"{name}: the top {len(top)} points by {self.cfg['metric']}\n"
                     "mean over seeds, band min-max over seeds", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small", loc="best")
        fig.tight_layout()
        self.save(plt, fig, "curves_top5.png")

    def rung_lines(self, np, plt):
        from matplotlib.lines import Line2D
        done = [r for r in self.rungs if math.isfinite(r["metric"]) and math.isfinite(r["rung"])]
        if not done:
            print(f"sweep report: no finite {self.cfg['metric']} in rungs.csv; no rungs.png")
            return
        order = sorted({r["rung"] for r in done})
        ticks = [f"rung {fmt(g)}\n~{median_steps([r for r in done if r['rung'] == g]):.0f} steps"
                 for g in order]
        trials = {}
        for r in done:
            trials.setdefault(r["trial"], []).append(r)
        fig, ax = plt.subplots(figsize=(7, 5))
        for rows in trials.values():
            rows.sort(key=lambda r: r["rung"])
            x, y = [order.index(r["rung"]) for r in rows], [r["metric"] for r in rows]
            if rows[-1]["decision"].strip() == "pruned":
                ax.plot(x, y, "-o", color="0.6", alpha=0.6, lw=0.8, ms=3)
                ax.plot(x[-1:], y[-1:], "x", color="0.45", ms=7, mew=1.5)
            else:
                ax.plot(x, y, "-o", color=self.colour.get(rows[0]["point"], "C0"), lw=1.2, ms=4)
        ax.set_xticks(range(len(order)), ticks)
        ax.set(ylabel=self.cfg["metric"], xlim=(-0.3, len(order) - 0.7))
        ax.legend([Line2D([], [], color="0.45", marker="x", ls="-", mew=1.5),
                   Line2D([], [], color="C0", marker="o")],
                  ["pruned (x: its last rung)", "promoted / final (colour: point)"],
                  fontsize="small")
        ax.set_title(f"{self.cfg['metric']} at each rung, {len(trials)} trials "
                     f"(successive halving, {self.cfg['goal']} is better)", fontsize=10)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        self.save(plt, fig, "rungs.png")


def median_steps(rows):
    steps = sorted(r["env_steps"] for r in rows)
    return steps[len(steps) // 2]


def safe(key):
    return re.sub(r"[^A-Za-z0-9_-]", "_", key)


def main():
    if len(sys.argv) != 2 or sys.argv[1].startswith("-"):
        print("usage: python3 scripts/sweep_plots.py REPORT_DIR", file=sys.stderr)
        return 2
    folder = sys.argv[1]
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: report folder not found")
    try:
        import matplotlib
        import numpy as np
    except ImportError:  # e.g. a pyenv python3 first on PATH: retry with Debian's
        system = "/usr/bin/python3"
        if os.path.exists(system) and os.path.realpath(sys.executable) != os.path.realpath(system):
            os.execv(system, [system, os.path.abspath(__file__)] + sys.argv[1:])
        raise InputError("numpy or matplotlib is missing: apt-get install python3-matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    report = Report(folder)
    params = report.cfg["params"]
    if report.samples:
        for key in params:
            report.metric_vs(np, plt, key)
        for i, kx in enumerate(params):
            for ky in params[i + 1:]:
                report.heatmap(np, plt, kx, ky)
    else:
        print(f"sweep report: no trial has a finite {report.note}; no metric_vs_*.png or "
              "heatmap_*.png")
    report.curves(np, plt)
    if report.cfg["halving"]:
        report.rung_lines(np, plt)
    for name in sorted(os.listdir(folder)):
        if STALE.match(name) and name not in report.written:  # from an earlier report
            os.unlink(os.path.join(folder, name))
            print(f"sweep report: removed {os.path.join(folder, name)} (not drawn this time)")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (InputError, OSError) as e:
        print(f"sweep report: error: {e}", file=sys.stderr)
        sys.exit(2)
