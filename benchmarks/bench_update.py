"""Where the time of one POLCO update goes, and what the chunked whole-batch passes save.

Builds the model ``polco train`` builds (Budgetary, PolcoPolicy + PCPO, torch set up as ``polco train`` does), takes
one warm-up update, then times ``--updates`` updates and prints the mean seconds per update of the rollout, the policy
step and the critic fit (the last two run side by side), and the time of one forward + backward pass of the actor's
log-probabilities over the whole batch (5,000 states on Budgetary) at once against the same pass in chunks of
``POLICY_CHUNK_SIZE`` states, and the time of ``cg_max_steps`` Fisher-vector products (a conjugate-gradient solve
makes one more) in the closed form PCPO uses and by TRPO's double backward pass, each with its set-up (best of 3),
over the update's Fisher states (every ``fisher_sub_sampling_factor``-th) and over the whole batch.

Usage::

    python benchmarks/bench_update.py --interpreter runs/interpreter.pt --data-dir ../shared/hazardworld
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from functools import partial
from pathlib import Path


def _timed(model, name: str, store: dict) -> None:
    method = getattr(model, name)

    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        result = method(*args, **kwargs)
        store[name] = store.get(name, 0.0) + time.perf_counter() - start
        return result

    setattr(model, name, wrapper)


def _pass_seconds(model, observations, actions, chunk: int, repeats: int = 3) -> float:
    """Best of ``repeats``: forward + backward of the summed log-probabilities over the batch, ``chunk`` at a time."""
    from sb3_polco.algos.common.buffers import index_observations

    n = len(actions)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for first in range(0, n, chunk):
            part = slice(first, min(first + chunk, n))
            model.policy.get_distribution(index_observations(observations, part)).log_prob(actions[part]).sum().backward()
        best = min(best, time.perf_counter() - start)
        model.policy.zero_grad()
    return best


def _fisher_seconds(model, observations, closed_form: bool, repeats: int = 3) -> float:
    """Best of ``repeats``: build the Fisher-vector product over ``observations`` and apply it ``cg_max_steps`` times."""
    import torch as th

    from sb3_polco.algos.common.fisher import categorical_fisher_product

    trainable = [param for param in model.policy.parameters() if param.requires_grad]
    log_prob = model.policy.get_distribution(observations).distribution.logits.sum()
    grads = th.autograd.grad(log_prob, trainable, allow_unused=True)
    actor_params = [param for param, grad in zip(trainable, grads, strict=True) if grad is not None]
    vector = th.randn(sum(param.numel() for param in actor_params), generator=th.Generator().manual_seed(0))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        if closed_form:
            product = categorical_fisher_product(model.policy, actor_params, observations, model.cg_damping)
        else:
            grad_kl = model._kl_gradient(actor_params, observations)
            product = partial(model.hessian_vector_product, actor_params, grad_kl)
        for _ in range(model.cg_max_steps):
            product(vector)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--interpreter", required=True, help="a budgetary interpreter from `polco pretrain`")
    parser.add_argument("--data-dir", default=os.environ.get("POLCO_DATA_DIR"))
    parser.add_argument("--updates", type=int, default=3)
    args = parser.parse_args()

    from sb3_polco.runtime import configure_torch

    threads = configure_torch()
    from sb3_polco.algos.common.surrogates import POLICY_CHUNK_SIZE, every_kth
    from sb3_polco.cli.training import TrainSettings, build_model
    from sb3_polco.envs.vec_env import HazardWorldVecEnv

    with tempfile.TemporaryDirectory() as out:
        settings = TrainSettings(data_dir=args.data_dir, interpreter=args.interpreter, out=out)
        settings.check()
        env = HazardWorldVecEnv(settings.kind, settings.n_envs, seed=0, split="train", data_dir=settings.data_dir)
        model = build_model(settings, env, Path(out))
        batch = model.n_steps * model.n_envs
        model.learn(batch)
        seconds: dict[str, float] = {}
        for name in ("collect_rollouts", "train", "_policy_step", "_train_critics"):
            _timed(model, name, seconds)
        model.learn(args.updates * batch, reset_num_timesteps=False)

        data = next(iter(model.rollout_buffer.get(batch_size=None)))
        actions = data.actions.long().flatten()
        whole = _pass_seconds(model, data.observations, actions, len(actions))
        chunked = _pass_seconds(model, data.observations, actions, POLICY_CHUNK_SIZE)
        fisher = {}
        for k in (model.fisher_sub_sampling_factor, 1):  # the update's Fisher states, then the whole batch
            states = every_kth(data.observations, k)
            fisher[len(actions[::k])] = (_fisher_seconds(model, states, closed_form=True),
                                         _fisher_seconds(model, states, closed_form=False))

    print(f"{threads} intra-op thread(s), {batch} steps per update, mean of {args.updates} updates (seconds):")
    print(f"  rollout {seconds['collect_rollouts'] / args.updates:.2f} | train() {seconds['train'] / args.updates:.2f}"
          f" = policy step {seconds['_policy_step'] / args.updates:.2f} beside critic fit "
          f"{seconds['_train_critics'] / args.updates:.2f}")
    print(f"actor forward + backward over {len(actions)} states: one pass {whole:.3f} s, chunks of "
          f"{POLICY_CHUNK_SIZE} {chunked:.3f} s ({whole / chunked:.2f}x)")
    for states, (closed, double) in fisher.items():
        print(f"{model.cg_max_steps} Fisher-vector products over {states} states: closed form {closed:.3f} s, "
              f"double backward {double:.3f} s ({double / closed:.2f}x)")


if __name__ == "__main__":
    main()
