"""What every benchmark prints about the machine it ran on."""

from __future__ import annotations

import platform
from pathlib import Path


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def generative_floor(scenario, simulations: int = 2000, depth: int = 8, repeat: int = 200) -> float:
    """The model work of one decision alone, in ms (median of `repeat`): `simulations` x `depth` steps of the
    scenario's paper-grid model from its start, 30 % of them fixes, called directly and with no tree. A search
    adds its tree, its bookkeeping and the calls through the solver's interface to this; the planner's
    decision time over it is the ratio to watch (absolute times differ 2x between machines)."""
    import time

    import numpy as np
    from numba import njit

    from w2l_mission.params import default_params
    from w2l_mission.problems.auv import build_auv_model
    from w2l_mission.problems.auv.grid.kernels import sampled_transition

    @njit(cache=False)
    def rollouts(start, mi, mf, simulations, depth):
        total = 0.0
        state = start.copy()
        for _ in range(simulations):
            state[:] = start
            for _ in range(depth):
                action = 1 if np.random.random() < 0.3 else 0
                r, c, o, terminal, cause = sampled_transition(state, action, mi, mf)
                total += r
                if terminal:
                    break
        return total

    auv = build_auv_model(scenario, default_params("cc-pomcp"))
    start = np.ascontiguousarray(auv.initial_state(None), np.float64)
    rollouts(start, auv.mi, auv.mf, 10, depth)
    times = []
    for _ in range(repeat):
        began = time.perf_counter()
        rollouts(start, auv.mi, auv.mf, simulations, depth)
        times.append(time.perf_counter() - began)
    return float(np.median(times)) * 1000.0
