"""Actor-critic policies with a cost value head, for PCPO, TRPO and FPO.

The cost head ``cost_value_net`` is a linear layer on the same latent value features as SB3's ``value_net`` (the
output of ``mlp_extractor.forward_critic``), so it works with any features extractor. Its name contains "value",
and it does not influence the action distribution, so TRPO-style actor-gradient code leaves it alone.

To use a custom policy with PCPO, subclass :class:`CostActorCriticPolicy` (or put :class:`CostValueMixin` in front of
an ``ActorCriticPolicy`` subclass) and register a name in :data:`policy_aliases` (shared by PCPO, TRPO and FPO)::

    from sb3_polco.algos.pcpo.policies import policy_aliases
    policy_aliases["MyPolicy"] = MyPolicy  # then PCPO("MyPolicy", env)

(Defined here, in ``common``, because the shared base class needs them; ``sb3_polco.algos.pcpo.policies`` is the
public, sb3-contrib style module.)
"""

import importlib
from functools import partial

import torch as th
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, BasePolicy, MultiInputActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_polco.entry_points import POLICY_ENTRY_POINTS

#: the logit of an action a policy's :meth:`~CostValueMixin.action_mask` rules out (sb3-contrib's
#: ``MaskableCategorical`` uses the same): probability 0, and a finite log-probability for the Fisher product
MASKED_LOGIT = -1e8


class CostValueMixin:
    """
    Adds a cost critic ``V_C`` to an SB3 ``ActorCriticPolicy`` (must come first in the bases).

    The head is built after the parent's networks and the optimizer is rebuilt so that it includes the head; the
    critic optimisation in PCPO trains ``value_net`` and ``cost_value_net`` together.
    """

    # Attributes of ActorCriticPolicy used here.
    mlp_extractor: nn.Module
    value_net: nn.Module
    ortho_init: bool
    share_features_extractor: bool
    optimizer_class: type[th.optim.Optimizer]
    optimizer_kwargs: dict
    vf_features_extractor: nn.Module

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)  # type: ignore[misc]
        self.cost_value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        if self.ortho_init:
            # Same gain as SB3 uses for value_net.
            self.cost_value_net.apply(partial(BasePolicy.init_weights, gain=1.0))
        # The parent created the optimizer before the cost head existed.
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[attr-defined, call-arg]

    def _latent_vf(self, obs: PyTorchObs) -> th.Tensor:
        # As ActorCriticPolicy.predict_values: critic features, then the critic part of the mlp_extractor.
        features = BasePolicy.extract_features(self, obs, self.vf_features_extractor)  # type: ignore[arg-type]
        return self.mlp_extractor.forward_critic(features)

    def predict_cost_values(self, obs: PyTorchObs) -> th.Tensor:
        """
        Cost value ``V_C(s)``: expected (γ_C-discounted) cost-to-go.

        :param obs: observation (tensor or dict of tensors)
        :return: cost values, shape ``(batch, 1)``
        """
        return self.cost_value_net(self._latent_vf(obs))

    def predict_values_and_costs(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """
        Reward value and cost value from one pass through the critic.

        :param obs: observation (tensor or dict of tensors)
        :return: ``(V(s), V_C(s))``, each of shape ``(batch, 1)``
        """
        latent_vf = self._latent_vf(obs)
        return self.value_net(latent_vf), self.cost_value_net(latent_vf)

    def action_mask(self, obs: PyTorchObs) -> th.Tensor | None:
        """
        The actions the policy may take in each state, or ``None`` for all of them (the default). A subclass that
        returns a mask gets it applied in every path to the action distribution (rollouts, updates, ``predict``).

        :param obs: observation (tensor or dict of tensors)
        :return: ``(batch, n_actions)`` bool, or ``None``
        """
        return None

    def _masked(self, distribution: Distribution, obs: PyTorchObs) -> Distribution:
        allowed = self.action_mask(obs)
        if allowed is None:
            return distribution
        logits = distribution.distribution.logits.masked_fill(~allowed, MASKED_LOGIT)  # type: ignore[attr-defined]
        return distribution.proba_distribution(action_logits=logits)  # type: ignore[call-arg]

    def _latents(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        # As ActorCriticPolicy.forward: the actor's and the critic's latent features.
        features = self.extract_features(obs)  # type: ignore[attr-defined]
        if self.share_features_extractor:
            return self.mlp_extractor(features)
        pi_features, vf_features = features
        return self.mlp_extractor.forward_actor(pi_features), self.mlp_extractor.forward_critic(vf_features)

    def get_distribution(self, obs: PyTorchObs) -> Distribution:
        return self._masked(super().get_distribution(obs), obs)  # type: ignore[misc]

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        actions, values, _, log_prob = self.forward_with_costs(obs, deterministic)
        return actions, values, log_prob

    def evaluate_actions(self, obs: PyTorchObs, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._masked(self._get_action_dist_from_latent(latent_pi), obs)  # type: ignore[attr-defined]
        return self.value_net(latent_vf), distribution.log_prob(actions), distribution.entropy()

    def forward_with_costs(
        self, obs: PyTorchObs, deterministic: bool = False
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """
        ``ActorCriticPolicy.forward`` that also returns the cost value, in a single pass (used to collect rollouts).

        :param obs: observation
        :param deterministic: whether to sample or use deterministic actions
        :return: action, value, cost value and log probability of the action
        """
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._masked(self._get_action_dist_from_latent(latent_pi), obs)  # type: ignore[attr-defined]
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        actions = actions.reshape((-1, *self.action_space.shape))  # type: ignore[attr-defined]
        return actions, self.value_net(latent_vf), self.cost_value_net(latent_vf), log_prob


class CostActorCriticPolicy(CostValueMixin, ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` (MLP) with a cost value head ``cost_value_net``; same constructor arguments."""


class CostActorCriticCnnPolicy(CostValueMixin, ActorCriticCnnPolicy):
    """SB3's ``ActorCriticCnnPolicy`` (Nature CNN) with a cost value head ``cost_value_net``; same arguments."""


class CostMultiInputActorCriticPolicy(CostValueMixin, MultiInputActorCriticPolicy):
    """SB3's ``MultiInputActorCriticPolicy`` (Dict observations) with a cost value head; same arguments."""


MlpPolicy = CostActorCriticPolicy
CnnPolicy = CostActorCriticCnnPolicy
MultiInputPolicy = CostMultiInputActorCriticPolicy


class PolicyAliases(dict):
    """SB3's name -> policy class table of the algorithms, in which the names of
    :data:`~sb3_polco.entry_points.POLICY_ENTRY_POINTS` (``"PolcoPolicy"``, ``"CFPolicy"``) resolve on first use:
    the algorithms need not import the policies to be imported. SB3 looks a name up with ``in`` then ``[]``; both
    know these names."""

    LAZY = POLICY_ENTRY_POINTS

    def __missing__(self, name: str) -> type[BasePolicy]:
        if name not in self.LAZY:
            raise KeyError(name)
        module, attribute = self.LAZY[name].split(":")
        self[name] = policy = getattr(importlib.import_module(module), attribute)
        return policy

    def __contains__(self, name: object) -> bool:
        return super().__contains__(name) or name in self.LAZY

    def get(self, name: str, default=None):
        if name in self:
            return self[name]  # through __missing__ for a lazy name (dict.get would not call it)
        return default

    def __iter__(self):
        return iter(self.names())

    def names(self) -> list[str]:
        """Every name, the lazy ones included."""
        return sorted({*self.keys(), *self.LAZY})


#: Policy names accepted by PCPO, TRPO and FPO (add entries to register custom policies).
policy_aliases: PolicyAliases = PolicyAliases(MlpPolicy=MlpPolicy, CnnPolicy=CnnPolicy, MultiInputPolicy=MultiInputPolicy)
