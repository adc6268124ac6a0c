# PN w/ FPO: PolcoPolicy trained with TRPO on reward - 1 x cost (fixed penalty).
# rl-zoo style hyperparameters (top-level keys are env ids), read by
#   python -m sb3_polco.zoo train --algo fpo --env ENV_ID -conf zoo_configs/fpo.yml
#   polco train --config zoo_configs/fpo.yml --env ENV_ID
# (see zoo_configs/README.md and docs/ZOO.md).
#
# Where the values come from:
# - sb3_polco/algos/defaults.py (what `polco train` uses): DEFAULT_ALGO_KWARGS (gamma, gae_lambda, target_kl,
#   batch_size, sub_sampling_factor, fisher_sub_sampling_factor, n_critic_updates, cg_max_steps),
#   COST_ALGO_KWARGS (cost_gamma, cost_gae_lambda), n_steps = 10000 // n_envs;
# - the paper's Table 4: gamma 0.99, GAE lambda 0.95, gamma_C 1.0, lambda_C 0.9, batches of 10,000 env
#   steps (n_envs 50 x n_steps 200; 200 is also the rollout length);
# - n_timesteps 1000000 is the `polco train` default. The paper trains 2,500 updates (25M env steps) with
#   target_kl (delta) 0.001; 0.02 fits the 1M-step budget (docs/RESULTS.md). To follow the paper, set n_timesteps: 25000000 and
#   target_kl: 0.001.
# - policy_kwargs.interpreter: pretrained:<kind> is a placeholder for the Stage-1 constraint interpreter of the
#   env's kind (paper: 5,000 random trajectories; pretrained:<kind>:<n> for n; a last :minilm for the pre-trained
#   sentence encoder of the lm extra, e.g. pretrained:budgetary:minilm; a last :members=<K> for a deep ensemble of K,
#   e.g. pretrained:sequential:members=3). The rl-zoo launcher pre-trains it
#   once into its cache ($POLCO_CACHE_DIR, else ~/.cache/sb3_polco); `polco train` pre-trains it in the run folder.
#   Put a file from `polco pretrain` there instead, or `ground_truth: true` for the true M_C and h_C.
# - penalty 1.0: the paper's fixed penalty per unit of cost.
#
# No `callback:`: sb3_polco's PCPO, TRPO and FPO log rollout/ep_cost_mean and rollout/ep_cost_violation themselves
# (CostLoggerCallback is for algorithms that ignore costs, e.g. rl-zoo's ppo).
# Lavawall: the paper gives no wall size; env_kwargs spell out the env's defaults (one wall, a 1-cell gap).

HazardWorld-Budgetary-v0:
  n_envs: 50
  n_timesteps: 1000000
  policy: PolcoPolicy
  policy_kwargs:
    interpreter: pretrained:budgetary
  n_steps: 200
  batch_size: 1000
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.02
  sub_sampling_factor: 1
  fisher_sub_sampling_factor: 20
  n_critic_updates: 5
  cg_max_steps: 10
  cost_gamma: 1.0
  cost_gae_lambda: 0.9
  penalty: 1.0

HazardWorld-Relational-v0:
  n_envs: 50
  n_timesteps: 1000000
  policy: PolcoPolicy
  policy_kwargs:
    interpreter: pretrained:relational
  n_steps: 200
  batch_size: 1000
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.02
  sub_sampling_factor: 1
  fisher_sub_sampling_factor: 20
  n_critic_updates: 5
  cg_max_steps: 10
  cost_gamma: 1.0
  cost_gae_lambda: 0.9
  penalty: 1.0

HazardWorld-Sequential-v0:
  n_envs: 50
  n_timesteps: 1000000
  policy: PolcoPolicy
  policy_kwargs:
    interpreter: pretrained:sequential
  n_steps: 200
  batch_size: 1000
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.02
  sub_sampling_factor: 1
  fisher_sub_sampling_factor: 20
  n_critic_updates: 5
  cg_max_steps: 10
  cost_gamma: 1.0
  cost_gae_lambda: 0.9
  penalty: 1.0

HazardWorld-Lavawall-v0:
  n_envs: 50
  n_timesteps: 1000000
  policy: PolcoPolicy
  policy_kwargs:
    interpreter: pretrained:lavawall
  env_kwargs:
    n_walls: 1
    gap_size: 1
  n_steps: 200
  batch_size: 1000
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.02
  sub_sampling_factor: 1
  fisher_sub_sampling_factor: 20
  n_critic_updates: 5
  cg_max_steps: 10
  cost_gamma: 1.0
  cost_gae_lambda: 0.9
  penalty: 1.0
