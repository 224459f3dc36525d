"""The paper's cell model, `paper-grid` (docs/DESIGN.md, "`paper-grid`"): `kernels.py` (the compiled transition, legal
actions, rollout and progress), `belief.py` (the particle filter), `model.py` (`GridModel`, the model contract's
operations) and `builder.py` (packing the arrays; registers the model's name)."""
