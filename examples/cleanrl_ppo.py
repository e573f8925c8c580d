#!/usr/bin/env python3
"""PPO in PyTorch on batchnav.VecEnv, one file, in the layout of CleanRL's
ppo_continuous_action.py (arguments, agent, rollout storage, GAE, clipped minibatch epochs).

    PYTHONPATH=build/python python3 examples/cleanrl_ppo.py --total-timesteps 200000

The hyperparameters default to those of the `tb3_4x4_simple_ppo_mlp_fast` preset (64 envs x 128
steps, 10 epochs of 4 minibatches, separate 400-300 ReLU actor and critic, learned log-std from
-0.5, actor lr 3e-4, critic lr 1e-3, no entropy bonus, advantages normalised, gradients clipped
at 0.5, truncated segments bootstrapped from info["final_obs"]). At the end the deterministic
policy (the actor's mean) is evaluated with batchnav's evaluator over --eval-episodes episodes,
and, with --target, training stops at the first rollout after which it reaches that success
rate (evaluated every --eval-every env steps).
"""

import argparse
import json
import os
import sys
import time

# torch's BLAS threads as --threads (read before torch loads its BLAS).
_threads = "1"
for _i, _a in enumerate(sys.argv):
    if _a == "--threads" and _i + 1 < len(sys.argv):
        _threads = sys.argv[_i + 1]
    elif _a.startswith("--threads="):
        _threads = _a.split("=", 1)[1]
os.environ.setdefault("OPENBLAS_NUM_THREADS", _threads)
os.environ.setdefault("OMP_NUM_THREADS", _threads)

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn as nn  # noqa: E402

import batchnav  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--world", default="tb3_4x4_simple")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--num-steps", type=int, default=128, help="rollout length per env")
    p.add_argument("--total-timesteps", type=int, default=300000)
    p.add_argument("--update-epochs", type=int, default=10)
    p.add_argument("--num-minibatches", type=int, default=4)
    p.add_argument("--lr-actor", type=float, default=3e-4)
    p.add_argument("--lr-critic", type=float, default=1e-3)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--clip-coef", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.0)
    p.add_argument("--vf-coef", type=float, default=1.0)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--hidden", default="400,300")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=1, help="torch and batchnav threads")
    p.add_argument("--eval-episodes", type=int, default=200)
    p.add_argument("--eval-every", type=int, default=0,
                   help="env steps between evaluations (0: only at the end)")
    p.add_argument("--target", type=float, default=0.0,
                   help="stop once an evaluation reaches this success rate (0: never)")
    p.add_argument("--json", help="write the summary here")
    return p.parse_args(argv)


def mlp(sizes, out, out_std):
    layers, d = [], sizes[0]
    for h in sizes[1:]:
        lin = nn.Linear(d, h)
        nn.init.orthogonal_(lin.weight, np.sqrt(2))
        nn.init.zeros_(lin.bias)
        layers += [lin, nn.ReLU()]
        d = h
    last = nn.Linear(d, out)
    nn.init.orthogonal_(last.weight, out_std)
    nn.init.zeros_(last.bias)
    return nn.Sequential(*layers, last)


class Agent(nn.Module):
    def __init__(self, obs_dim, hidden):
        super().__init__()
        self.critic = mlp([obs_dim] + hidden, 1, 1.0)
        self.actor_mean = mlp([obs_dim] + hidden, 2, 0.01)
        self.actor_logstd = nn.Parameter(torch.full((1, 2), -0.5))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        mean = self.actor_mean(x)
        logstd = self.actor_logstd.expand_as(mean)
        std = torch.exp(logstd)
        if action is None:
            action = mean + std * torch.randn_like(mean)
        # The diagonal Gaussian in closed form (as batchnav's PPO).
        logp = (-0.5 * ((action - mean) / std) ** 2 - logstd - 0.5 * np.log(2 * np.pi)).sum(1)
        entropy = (0.5 + 0.5 * np.log(2 * np.pi) + logstd).sum(1)
        return action, logp, entropy, self.critic(x)


def main(argv=None):
    args = parse_args(argv)
    if args.target and not args.eval_every:
        raise SystemExit("cleanrl_ppo: --target needs --eval-every (the evaluations it stops at)")
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    batch_size = args.num_envs * args.num_steps
    minibatch_size = batch_size // args.num_minibatches
    num_iterations = max(1, args.total_timesteps // batch_size)

    envs = batchnav.VecEnv(args.world, args.num_envs, seed=args.seed, threads=args.threads)
    obs_dim = envs.single_observation_space.shape[0]
    agent = Agent(obs_dim, [int(h) for h in args.hidden.split(",")])
    optimizer = torch.optim.Adam([
        {"params": list(agent.actor_mean.parameters()) + [agent.actor_logstd], "lr": args.lr_actor},
        {"params": agent.critic.parameters(), "lr": args.lr_critic},
    ], eps=1e-5)

    obs = torch.zeros((args.num_steps, args.num_envs, obs_dim))
    actions = torch.zeros((args.num_steps, args.num_envs, 2))
    logprobs = torch.zeros((args.num_steps, args.num_envs))
    rewards = torch.zeros((args.num_steps, args.num_envs))
    dones = torch.zeros((args.num_steps, args.num_envs))
    values = torch.zeros((args.num_steps, args.num_envs))

    def deterministic(o):
        with torch.no_grad():
            return agent.actor_mean(torch.from_numpy(o)).numpy()

    def evaluate():
        return batchnav.evaluate_policy(deterministic, args.world, episodes=args.eval_episodes,
                                        threads=args.threads)

    global_step, train_s, evals, last_eval = 0, 0.0, [], None
    next_obs = torch.from_numpy(envs.reset(seed=args.seed)[0].copy())
    next_eval = args.eval_every
    reached = None
    for iteration in range(1, num_iterations + 1):
        t0 = time.perf_counter()
        for step in range(args.num_steps):
            global_step += args.num_envs
            obs[step] = next_obs
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            values[step] = value.flatten()
            actions[step], logprobs[step] = action, logprob
            o, r, term, trunc, info = envs.step(action.numpy())
            r = torch.from_numpy(r.copy())
            if trunc.any():  # a timeout is not the end of the task: bootstrap its value
                idx = np.flatnonzero(trunc)
                with torch.no_grad():
                    fin = torch.from_numpy(info["final_obs"][idx].copy())
                    r[idx] += args.gamma * agent.get_value(fin).flatten()
            rewards[step] = r
            dones[step] = torch.from_numpy((term | trunc).astype(np.float32))
            next_obs = torch.from_numpy(o.copy())

        with torch.no_grad():  # GAE; dones[t] ends the segment of step t
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            lastgaelam = 0
            for t in reversed(range(args.num_steps)):
                nextvalues = next_value if t == args.num_steps - 1 else values[t + 1]
                nonterminal = 1.0 - dones[t]
                delta = rewards[t] + args.gamma * nextvalues * nonterminal - values[t]
                advantages[t] = lastgaelam = \
                    delta + args.gamma * args.gae_lambda * nonterminal * lastgaelam
            returns = advantages + values

        b_obs, b_logprobs = obs.reshape(-1, obs_dim), logprobs.reshape(-1)
        b_actions, b_advantages = actions.reshape(-1, 2), advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        b_inds = np.arange(batch_size)
        for epoch in range(args.update_epochs):
            np.random.shuffle(b_inds)
            for start in range(0, batch_size, minibatch_size):
                mb = b_inds[start:start + minibatch_size]
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb],
                                                                              b_actions[mb])
                ratio = (newlogprob - b_logprobs[mb]).exp()
                adv = b_advantages[mb]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg_loss = torch.max(-adv * ratio,
                                    -adv * torch.clamp(ratio, 1 - args.clip_coef,
                                                       1 + args.clip_coef)).mean()
                v_loss = 0.5 * ((newvalue.view(-1) - b_returns[mb]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + v_loss * args.vf_coef
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()
        train_s += time.perf_counter() - t0

        if args.eval_every and global_step >= next_eval:
            next_eval += args.eval_every
            e = last_eval = evaluate()
            evals.append((global_step, e["success_rate"]))
            print(f"step {global_step}: success {e['success_rate']:.3f} "
                  f"({train_s:.1f} s of training)", flush=True)
            if args.target and e["success_rate"] >= args.target:
                reached = global_step
                break

    # The final evaluation: the last periodic one when it was made at this step.
    final = last_eval if evals and evals[-1][0] == global_step else evaluate()
    summary = {"world": args.world, "env_steps": global_step, "train_s": train_s,
               "reached_target_at": reached, "evaluations": evals, "eval": final}
    print(f"done: {global_step} env steps in {train_s:.1f} s of training; deterministic success "
          f"{final['success_rate']:.3f} over {final['episodes']} episodes", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    envs.close()
    return summary


if __name__ == "__main__":
    main()
