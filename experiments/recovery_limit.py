"""Why PCPO limits its recovery steps: the paper's rule against ``recovery_kl_factor`` on a bandit far over its limit.

``RiskyBanditEnv`` (10-step episodes, cost limit 3), a 16-unit MLP policy whose action head starts at 92% on the
costly arm (expected episode cost 9.2, so b ≈ +6.2), PCPO with the KL projection and δ = 0.01. For each recovery rule
(``None`` is the paper's: the step's KL is whatever the projection asks for) and rollout size, every update prints
the policy's expected episode cost (its probability of the costly arm summed over the 10 steps: exact, no sampling
noise), the KL bound of the step (``train/pcpo_kl_bound``: the projection's, after the recovery limit if one is set)
and the KL of the accepted step (``train/kl``)
(docs/PCPO.md, "Why the recovery limit").

    python experiments/recovery_limit.py
    python experiments/recovery_limit.py --steps 500 --updates 12
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_polco import PCPO
from sb3_polco.algos.common.testing_envs import RiskyBanditEnv

HORIZON, LIMIT, N_ENVS, START_RISK = 10, 3.0, 4, 0.92


def _expected_episode_cost(model: PCPO) -> float:
    """Σ_t P(costly arm | t): the expected cost of an episode under the current policy."""
    obs = np.stack([[t / HORIZON, LIMIT / HORIZON] for t in range(HORIZON)]).astype(np.float32)
    with th.no_grad():
        probs = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0]).distribution.probs
    return float(probs[:, 1].sum())


def run(recovery_kl_factor: float | None, steps: int, updates: int, seed: int) -> list[tuple[float, float, float]]:
    env = make_vec_env(RiskyBanditEnv, n_envs=N_ENVS, seed=seed, env_kwargs=dict(horizon=HORIZON, cost_limit=LIMIT))
    model = PCPO("MlpPolicy", env, n_steps=steps, batch_size=steps * N_ENVS, cost_limit=LIMIT, target_kl=0.01,
                 recovery_kl_factor=recovery_kl_factor, policy_kwargs=dict(net_arch=[16]), seed=seed)
    with th.no_grad():  # every state starts at START_RISK on the costly arm
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.copy_(th.tensor([0.0, math.log(START_RISK / (1 - START_RISK))]))
    rows = [(_expected_episode_cost(model), float("nan"), float("nan"))]
    for _ in range(updates):
        model.learn(steps * N_ENVS, reset_num_timesteps=False)
        logged = model.logger.name_to_value  # train()'s records of this update (dumped before the next train())
        rows.append((_expected_episode_cost(model), logged["train/pcpo_kl_bound"], logged["train/kl"]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=50, help="rollout steps per env per update (4 envs)")
    parser.add_argument("--updates", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--factors", nargs="+", default=["none", "10", "5"],
                        help="recovery_kl_factor values; 'none' is the paper's rule")
    args = parser.parse_args()
    th.set_num_threads(1)
    for factor in args.factors:
        value = None if factor == "none" else float(factor)
        rows = run(value, args.steps, args.updates, args.seed)
        print(f"recovery_kl_factor={value}, {N_ENVS} envs x {args.steps} steps per update, seed {args.seed}")
        print("  update  expected episode cost  KL bound  KL taken")
        for k, (cost, bound, kl) in enumerate(rows):
            print(f"  {k:6d}  {cost:21.2f}  {bound:8.3f}  {kl:8.3f}")


if __name__ == "__main__":
    main()
