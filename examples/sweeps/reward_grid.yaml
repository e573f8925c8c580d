# The full grid of reward_halving.yaml: every point and seed trained to the whole budget.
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
