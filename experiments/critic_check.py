"""How well can POLCO's critics fit their targets? The two measurements behind two design choices.

``body``: fit the discounted return (γ 0.99) of random-policy Budgetary steps offline with the policy body
(PolcoFeaturesExtractor, ground-truth masks) and a 64-unit head; held-out explained variance for the paper's
5-dim vector with a final ReLU, without it, and a 64-dim vector (docs/POLICIES.md, "The network").

``loss``: on one rollout of the initial PolcoPolicy (50 envs x 200 steps), train the critics (reward and cost
heads on one critic body) for 30 epochs with the plain sum of the two MSE losses, the reward loss alone, and each
loss divided by its targets' variance (PCPO's choice); training-set explained variance of each head
(docs/PCPO.md, step 10).

    python experiments/critic_check.py body
    python experiments/critic_check.py loss
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
import torch.nn.functional as F

from sb3_polco import PCPO
from sb3_polco.envs import HazardWorldVecEnv
from sb3_polco.policies.extractors import PolcoFeaturesExtractor
from sb3_polco.policies.polco_vec_env import PolcoVecEnv


def _random_policy_returns(n_envs: int = 50, steps: int = 800, seed: int = 0):
    rng = np.random.default_rng(seed)
    env = PolcoVecEnv(HazardWorldVecEnv("budgetary", n_envs, seed=seed), None)  # ground-truth masks
    obs = env.reset()
    observations: dict[str, list] = {key: [] for key in obs}
    rewards, dones = [], []
    for _ in range(steps):
        for key in obs:
            observations[key].append(obs[key].copy())
        obs, reward, done, _ = env.step(rng.choice(4, size=n_envs, p=[0.2, 0.2, 0.4, 0.2]))
        rewards.append(reward)
        dones.append(done)
    returns, running = np.zeros((steps, n_envs), dtype=np.float32), np.zeros(n_envs)
    for t in reversed(range(steps)):
        running = rewards[t] + 0.99 * running * (1 - dones[t])
        returns[t] = running
    stacked = {key: th.as_tensor(np.concatenate(values)) for key, values in observations.items()}
    return env.observation_space, stacked, th.as_tensor(returns.reshape(-1))


def body_check() -> None:
    space, obs, target = _random_policy_returns()
    n = len(target)
    order = th.randperm(n, generator=th.Generator().manual_seed(0))
    train, test = order[: n * 3 // 4], order[n * 3 // 4 :]
    print(f"{n} steps, return variance {target.var().item():.3f}")
    variants = {"5-dim vector + ReLU (before)": dict(vector_dim=5, final_relu=True),
                "5-dim vector, no ReLU (now)": dict(vector_dim=5, final_relu=False),
                "64-dim vector, no ReLU": dict(vector_dim=64, final_relu=False)}
    for label, variant in variants.items():
        th.manual_seed(0)
        body = PolcoFeaturesExtractor(space, None, vector_dim=variant["vector_dim"])
        if variant["final_relu"]:
            body.dense.append(th.nn.ReLU())
        head = th.nn.Sequential(th.nn.Linear(body.features_dim, 64), th.nn.Tanh(), th.nn.Linear(64, 1))
        optimizer = th.optim.Adam([*body.parameters(), *head.parameters()], lr=1e-3)
        start = time.perf_counter()
        for _ in range(15):
            shuffled = train[th.randperm(len(train))]
            for i in range(0, len(shuffled), 1000):
                batch = shuffled[i : i + 1000]
                loss = F.mse_loss(head(body({k: v[batch] for k, v in obs.items()})).squeeze(-1), target[batch])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        with th.no_grad():
            prediction = head(body({k: v[test] for k, v in obs.items()})).squeeze(-1)
        explained = 1 - (target[test] - prediction).var() / target[test].var()
        print(f"{label}: held-out explained variance {explained.item():.3f} ({time.perf_counter() - start:.0f} s)")


def loss_check() -> None:
    from stable_baselines3.common.callbacks import CallbackList

    for mode in ("sum", "reward only", "variance-normalised"):
        env = HazardWorldVecEnv("budgetary", 50, seed=0)
        model = PCPO("PolcoPolicy", env, n_steps=200, batch_size=1000, policy_kwargs=dict(ground_truth=True), seed=0)
        model._setup_learn(10**6, None)
        callback = CallbackList([])
        callback.init_callback(model)
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=200)
        buffer = model.rollout_buffer
        actor = [p for name, p in model.policy.named_parameters()
                 if name.startswith(("features_extractor", "mlp_extractor.policy", "action_net"))]
        reward_var, cost_var = float(buffer.returns.var()), float(buffer.cost_returns.var())
        for _ in range(30):
            for batch in buffer.get(1000):
                values, costs = model.policy.predict_values_and_costs(batch.observations)
                reward_loss = F.mse_loss(batch.returns, values.flatten())
                cost_loss = F.mse_loss(batch.cost_returns, costs.flatten())
                loss = {"sum": reward_loss + cost_loss, "reward only": reward_loss,
                        "variance-normalised": reward_loss / reward_var + cost_loss / cost_var}[mode]
                model.policy.optimizer.zero_grad()
                loss.backward()
                for param in actor:
                    param.grad = None
                model.policy.optimizer.step()
        with th.no_grad():
            pairs = [(model.policy.predict_values_and_costs(b.observations), b) for b in buffer.get(2000)]
        values = th.cat([v.flatten() for (v, _), _ in pairs])
        costs = th.cat([c.flatten() for (_, c), _ in pairs])
        returns = th.cat([b.returns for _, b in pairs])
        cost_returns = th.cat([b.cost_returns for _, b in pairs])
        print(f"{mode}: explained variance reward {1 - ((returns - values).var() / returns.var()).item():.2f}, "
              f"cost {1 - ((cost_returns - costs).var() / cost_returns.var()).item():.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("check", choices=["body", "loss"])
    args = parser.parse_args()
    th.set_num_threads(1)
    body_check() if args.check == "body" else loss_check()


if __name__ == "__main__":
    main()
