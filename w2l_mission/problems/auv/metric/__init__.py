"""The vehicle's navigation in metres, `metric` (docs/DESIGN.md, "`metric`"): `kernels.py` (the collision
raster's look-ups, the compiled transition, legal actions, rollout and progress), `navigator.py` (a learning
navigator's Kalman kernels), `belief.py` (the particle filter), `route.py` (the stations flown), `model.py`
(`MetricModel`, the model contract's operations) and `builder.py` (packing the arrays; registers the model's
name)."""
