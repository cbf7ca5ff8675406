"""P(f) of the Z = 4 grains and the contact-angle fabric, pooled over five packings.

``python docs/examples/force_statistics.py [OUT.png]`` (default ``force_statistics.png``).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import forces  # noqa: E402
import packing  # noqa: E402
import stats  # noqa: E402
from stats import plot  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "force_statistics.png"
f4, angles = [], []
for seed in range(1, 6):
    net = forces.contact_network(packing.jam(packing.Scene(n=256, pressure=1e-5, seed=seed)))
    sol = forces.solve_forces(net)
    pop = stats.contact_populations(net, sol, population="z4")
    f4.append(pop.forces / np.mean(pop.forces))
    angles.append(stats.contact_angles(net))
pf = stats.force_distribution(np.concatenate(f4))
print(f"{pf.n} forces on Z = 4 grains, <f^2>/<f>^2 = {np.mean(np.concatenate(f4) ** 2):.3f}")

fig = plt.figure(figsize=(9, 4))
ax1 = fig.add_subplot(1, 2, 1)
plot.force_distribution(pf, ax=ax1)
ax2 = fig.add_subplot(1, 2, 2, projection="polar")
plot.fabric_rose(stats.angle_histogram(np.concatenate(angles)), ax=ax2)
fig.tight_layout()
fig.savefig(out, dpi=90)
