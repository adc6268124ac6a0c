"""Policy names the algorithms resolve on first use, as ``"module:attribute"`` (like gymnasium's env entry points).

``PCPO("PolcoPolicy", env)`` works whichever module the user imported first, while the algorithms never import
the policies package (which imports them): :class:`~sb3_polco.algos.common.policies.PolicyAliases` looks a name up
here when it is not yet in the table.
"""

POLICY_ENTRY_POINTS = {
    "PolcoPolicy": "sb3_polco.policies.polco_policy:PolcoPolicy",
    "CFPolicy": "sb3_polco.policies.polco_policy:ConstraintFusionPolicy",
}
