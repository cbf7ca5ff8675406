"""Walled packings under a stress ratio σ_yy/σ_xx = 1.2, and the theory with β fitted to it.

``python docs/examples/anisotropic_stress.py [OUT.png]`` (default ``anisotropic_stress.png``).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import entropy  # noqa: E402
import packing  # noqa: E402
import stats  # noqa: E402
from entropy.compare import z4_groups  # noqa: E402
from stats import plot  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "anisotropic_stress.png"
scene = packing.Scene(n=1024, boundary="walls", pressure=1e-4, stress_ratio=1.2)
ps = [packing.jam(scene.replace(seed=seed)) for seed in range(1, 7)]
print(f"{sum(p.converged for p in ps)} of {len(ps)} packings converged; aspect L_x/L_y "
      f"{min(p.box[0] / p.box[1] for p in ps):.2f}-{max(p.box[0] / p.box[1] for p in ps):.2f}")

loads = entropy.mean_loads(ps)                      # the Z = 4 grains > 4 diameters from walls
fabric = np.concatenate(z4_groups(ps)[1])           # their own angle sets
fit = entropy.fit_beta(fabric, loads, samples=200_000)
zero = entropy.solve_recursion(fabric, fabric_weight="matched", samples=200_000)
print(f"packings: <w_y>/<w_x> = {loads.ratio:.3f} +- {loads.ratio_err:.3f}")
print(f"beta = 0: {zero.loads[1] / zero.loads[0]:.3f}; {entropy.load_test(zero, loads).message}")
print(f"fitted beta = ({fit.beta[0]:+.3f}, {fit.beta[1]:+.3f}): {fit.message}")

fig = plt.figure(figsize=(9, 4))
ax1 = fig.add_subplot(1, 2, 1, projection="polar")
plot.fabric_rose(stats.angle_histogram(fabric.ravel()), ax=ax1)
ax1.set_title("contact angles of the bulk Z = 4 grains", fontsize=9)
ax2 = fig.add_subplot(1, 2, 2)
ax2.bar([0, 1, 2], [loads.ratio, zero.loads[1] / zero.loads[0],
                    fit.result.loads[1] / fit.result.loads[0]],
        yerr=[loads.ratio_err, 0, 0], color=["k", "C0", "C1"], capsize=3)
ax2.set_xticks([0, 1, 2], ["packings", "beta = 0", "fitted beta"])
ax2.set_title("the load ratio: packings and theory", fontsize=9)
ax2.set_ylim(0.95, None)
ax2.set_ylabel("<w_y> / <w_x> of the Z = 4 grains")
fig.tight_layout()
fig.savefig(out, dpi=90)
