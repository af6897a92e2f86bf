"""Cost per point of nicil from Python: module call (library built per call, cold), a kept Nicil
(cold), and a kept Nicil with warm states after a 1 % move of rho and T, as a particle code calls it.

    python examples/python/warm.py [N]
"""
import sys
import time

import numpy as np

import nicil

n = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
rng = np.random.default_rng(1)
rho = 10.0 ** rng.uniform(-19, -10, n)
T = 10.0 ** rng.uniform(1, 3, n)
B = 1.43e-7 * np.sqrt(rho / (2.38095236 * 1.67262158e-24))


def best(f, reps=3):
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return min(t)


lib = nicil.Nicil()
state = lib.new_state(n)
lib.eta(rho, T, B, state)
rows = [
    ("nicil.eta (module, cold)", best(lambda: nicil.eta(rho, T, B))),
    ("Nicil.eta (kept, cold)", best(lambda: lib.eta(rho, T, B))),
]
moved = [(rho * (1 + 0.01 * k), T * (1 - 0.01 * k)) for k in range(1, 4)]
t0 = time.perf_counter()
for r, t in moved:
    lib.eta(r, t, B, state)
rows.append(("Nicil.eta (kept, warm, 1 % moves)", (time.perf_counter() - t0) / len(moved)))
for name, t in rows:
    print(f"{name:36s} {1e9 * t / n:9.0f} ns per point  ({n} points)")
