"""Make a packing, judge it, solve its forces and draw the force chains.

``python docs/examples/make_a_packing.py [OUT.png]`` (default ``make_a_packing.png``).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import forces  # noqa: E402
import packing  # noqa: E402
from forces.plot import draw_force_chains  # noqa: E402
from packing.plot import draw_packing  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "make_a_packing.png"
p = packing.jam(packing.Scene(n=256, pressure=1e-5, seed=3))
st = p.stability()
print(f"{p.message}: phi = {p.phi:.4f}, excess = {p.excess}, {p.n_rattlers} rattlers")
print(f"Hessian ({st.energy}): {st.message}")
net = forces.contact_network(p)
sol = forces.solve_forces(net)
print(f"forces: {sol.status.value}, balance residual {sol.residual:.1e}")

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 4.5))
draw_packing(p, ax=ax1, title="disks (rattlers grey)")
draw_force_chains(net, sol, ax=ax2, title="contact forces from geometry")
fig.tight_layout()
fig.savefig(out, dpi=90)
