#!/usr/bin/env python3
"""An Optuna study over reward keys, each trial a `batchnav.train` run in this process.

    PYTHONPATH=build/python python3 examples/optuna_sweep.py --trials 20 --steps 100000 \\
        --storage sqlite:///out/optuna.db --out out/optuna

Each trial samples reward.arrive, reward.collision and reward.progress, trains the preset for
--steps env steps with selection evaluations every --report-every steps (`train.select_every`),
and reports each selection's success rate to Optuna as an intermediate value; the median pruner
stops a trial whose report falls below the median of earlier trials at that step (the trainer's
callback returns False: the run stops at that update with a checkpoint). The objective is the
final deterministic evaluation's success rate, ties broken by fewer steps to the target. The
study lives in SQLite (--storage), so a rerun with the same --study-name continues it.
"""

import argparse
import json
import os

import optuna

import batchnav


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--preset", default="tb3_4x4_simple_ppo_mlp_fast")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--steps", type=int, default=100000, help="env steps per trial")
    p.add_argument("--report-every", type=int, default=8192,
                   help="env steps between intermediate reports")
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--storage", default="sqlite:///optuna.db")
    p.add_argument("--study-name", default="batchnav-reward")
    p.add_argument("--out", default="optuna-runs",
                   help="a run folder per trial below this (OUT/STUDY_NAME/trialN)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", help="write the best trial here")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=args.study_name, storage=args.storage, load_if_exists=True,
        direction="maximize",
        pruner=optuna.pruners.MedianPruner(n_startup_trials=2, n_warmup_steps=0))
    # Seeded by the trials already in the study, so that a rerun does not repeat the first
    # run's draws.
    study.sampler = optuna.samplers.TPESampler(seed=args.seed + len(study.trials))

    def objective(trial):
        rewards = {
            "reward.arrive": trial.suggest_float("arrive", 20.0, 200.0),
            "reward.collision": trial.suggest_float("collision", -200.0, -10.0),
            "reward.progress": trial.suggest_float("progress", 50.0, 800.0, log=True),
        }
        pruned = []

        def report(r):
            if r["kind"] != "selection":
                return True
            trial.report(r["success_rate"], r["env_steps"])
            if trial.should_prune():
                pruned.append(r["env_steps"])
                return False  # stops the run at this update boundary
            return True

        out = os.path.join(args.out, args.study_name, f"trial{trial.number}")
        s = batchnav.train(args.preset, out, callback=report, force=True, threads=args.threads,
                           config=dict(rewards, **{
                               "train.steps": args.steps, "run.seed": args.seed,
                               "train.select_every": args.report_every,
                               "train.select_episodes": args.eval_episodes,
                               "train.eval_episodes": args.eval_episodes}))
        if pruned:
            raise optuna.TrialPruned(f"pruned at {pruned[0]} env steps")
        e = s["eval"]
        trial.set_user_attr("mean_steps", e["mean_steps"])
        return e["success_rate"] - 1e-6 * e["mean_steps"]

    study.optimize(objective, n_trials=args.trials)
    states = [t.state.name for t in study.trials]
    best = study.best_trial
    print(f"{len(study.trials)} trials ({states.count('COMPLETE')} complete, "
          f"{states.count('PRUNED')} pruned); best #{best.number}: {best.params} -> "
          f"{best.value:.4f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"best": {"number": best.number, "params": best.params,
                                "value": best.value},
                       "states": states}, f, indent=2)
    return study


if __name__ == "__main__":
    main()
