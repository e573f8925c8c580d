# A sweep that runs in about 10 s on 2 cores: 4 points x 2 seeds, two rungs.
base: tb3_4x4_simple_ppo_mlp_fast
set: {train.eval_episodes: 50}
budget: 16384
seeds: [1, 2]
search: grid
params:
  reward.arrive: [80, 160]
  reward.collision: {min: -200, max: -50, num: 2}
metric: eval.success_rate
tiebreak: eval.mean_steps
halving: {eta: 2, min_budget: 8192}
