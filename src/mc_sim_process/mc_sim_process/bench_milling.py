"""Micro-benchmark of the milling kernel with prescribed kinematics (no drives).

``python -m mc_sim_process.bench_milling`` prints ns per :func:`~mc_sim_process.milling.step`
for Example 1 (z = 3, 1200 rpm, 12 mm/s) and Example 2 (z = 6 with run-out, 24 mm/s) at
dt = 20 us and dy = 1 um, in the stationary cut. The kernel runs inside the compiled loop
:func:`~mc_sim_process.milling.run_prescribed`, i.e. as the direct engine would call it.
The figure is the minimum over repetitions (the machine is shared; medians are noisier).
"""

from __future__ import annotations

import math
import time

import numpy as np

from mc_sim_process.kienzle import KienzleMaterial
from mc_sim_process.milling import MillingParams, initial_state, kernel_params, run_prescribed

ST50 = KienzleMaterial(k_c11=1499.0, one_minus_m_c=0.71, k_f11=351.0, one_minus_m_f=0.30,
                       k_p11=274.0, one_minus_m_p=0.51)

CASES = {
    "example1 (z=3, 1200 rpm, 12 mm/s)": ((0.025, 0.025, 0.025), 0.012),
    "example2 (z=6, run-out, 24 mm/s)": ((0.025, 0.025, 0.025, 0.02505, 0.02510, 0.025), 0.024),
}


def ns_per_step(radii, v_f, dt=2e-5, steps=10000, reps=30, n_rpm=1200.0) -> tuple[float, float]:
    """(min, median) ns per step in the stationary cut."""
    par = MillingParams(a_p=1e-3, y_W=0.03, x_A0=-0.0255, y_A0=0.015, radii=tuple(radii), material=ST50)
    xb, teeth = initial_state(par)
    p = kernel_params(par)
    out = np.zeros(4)
    none = (np.zeros((0, 4)), np.zeros(0, dtype=np.int64), np.zeros((0, par.z, 0)), np.zeros((0, 7)))
    omega = n_rpm / 60.0 * 2.0 * math.pi
    k = int(round(0.8 / dt))  # well into the stationary cut (x_A >= -0.020 m after 0.46 s / 0.23 s)
    run_prescribed(xb, teeth, p, out, 0, k, dt, 0.0, omega, 0.0, v_f, 0.0, *none, 0)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        run_prescribed(xb, teeth, p, out, k, steps, dt, 0.0, omega, 0.0, v_f, 0.0, *none, 0)
        times.append((time.perf_counter() - t0) / steps * 1e9)
        k += steps
    return min(times), float(np.median(times))


def main() -> None:
    for name, (radii, v_f) in CASES.items():
        best, med = ns_per_step(radii, v_f)
        print(f"{name}: {best:.0f} ns/step (min), {med:.0f} ns/step (median)")


if __name__ == "__main__":
    main()
