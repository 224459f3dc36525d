"""The constrained POMDP: a generic compiled tree search (POMCP, CC-POMCP), the AUV model, its particle
belief, the static baselines and the Tiger check problem.

Import the submodules (`search`, `model`, `belief`, `planner`, `static`, `tiger`) directly; this package
imports nothing on its own so that `w2l --help` does not load compiled code.
"""
