# A reward sweep on tb3_4x4_simple: 27 points x 3 seeds, with successive halving (eta 3: the
# best third of the points at each rung goes on). docs/SWEEPS.md has its results and the
# command. reward_grid.yaml is the same sweep without halving.
base: tb3_4x4_simple_ppo_mlp_fast
set: {env.max_steps: 600}
budget: 300000
seeds: [1, 2, 3]
search: grid
params:
  reward.arrive: [80, 120, 160]
  reward.collision: [-200, -100, -50]
  reward.progress: {min: 100, max: 1000, log: true, num: 3}
metric: eval.success_rate
tiebreak: eval.mean_steps
halving: {eta: 3, min_budget: 33000}
