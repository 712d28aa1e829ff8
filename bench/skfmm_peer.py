"""Outside peer for BENCHMARKS.md (not a test): scikit-fmm's second-order fast marching
on the paper's analytic surface (Eq. 8, R0 = 2 mm, n x n over +-1.2 mm), the same case
as `cargo bench --bench solvers`.

Run: pip install scikit-fmm numpy && python3 bench/skfmm_peer.py
The zero contour of phi = rho - R0/2 is the feature's edge; travel time at speed 1/tan(alpha)
is the height (bump). Times are best of 3 (n <= 1024) or one run. Also writes
bench/skfmm.csv, which `cargo bench --bench solvers` adds to its plot.
"""
import time

import numpy as np
import skfmm

R0, HALF = 2000.0, 1200.0
rows = ["solver,n,alpha0_deg,max_err_pct,rms_err_pct,time_ms"]
print("| solver | n | alpha0 | max error (% of peak) | RMS error (%) | time (ms) |")
print("|---|---|---|---|---|---|")
for n in (256, 512, 1024, 2048, 4096):
    for a0deg in ((1.0, 10.0) if n == 256 else (1.0,)):
        a0 = np.radians(a0deg)
        x = np.linspace(-HALF, HALF, n)
        dx = x[1] - x[0]
        X, Y = np.meshgrid(x, x)
        rho = np.hypot(X, Y)
        inside = rho <= R0 / 2
        f = np.where(inside, a0 * np.sin(2 * np.pi * rho / R0), 0.0)
        exact = np.where(inside, a0 * R0 / (2 * np.pi) * (np.cos(2 * np.pi * rho / R0) + 1), 0.0)
        phi = np.ma.MaskedArray(rho - R0 / 2, mask=~inside & (rho > R0 / 2 + 2 * dx))
        speed = 1.0 / np.maximum(f, 1e-12)
        best, h = 1e9, None
        for _ in range(3 if n <= 1024 else 1):
            t = time.perf_counter()
            tt = skfmm.travel_time(phi, speed, dx=[float(dx), float(dx)], order=2)
            best = min(best, time.perf_counter() - t)
            h = np.where(inside, np.ma.filled(tt, 0.0), 0.0)
        peak = a0 * R0 / np.pi
        err = np.abs(h - exact)
        mx, rms = err.max() / peak * 100, np.sqrt((err**2).mean()) / peak * 100
        print(f"| scikit-fmm order 2 | {n} | {a0deg:g} | {mx:.5f} | {rms:.5f} | {best * 1e3:.1f} |")
        rows.append(f"scikit-fmm,{n},{a0deg:g},{mx:.6f},{rms:.6f},{best * 1e3:.4f}")
with open("bench/skfmm.csv", "w") as out:
    out.write("\n".join(rows) + "\n")
