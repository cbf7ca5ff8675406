"""H per layer across five periodic packings, and the test of dH/dx = 0.

``python docs/examples/h_across_layers.py [OUT.png]`` (default ``h_across_layers.png``).
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import entropy  # noqa: E402
import packing  # noqa: E402
import stats  # noqa: E402
from stats import plot  # noqa: E402

out = sys.argv[1] if len(sys.argv) > 1 else "h_across_layers.png"
ps = [packing.jam(packing.Scene(n=256, pressure=1e-5, seed=s)) for s in range(1, 6)]
le = stats.layer_entropy(ps, axis="x", n_layers=8)
hc = entropy.check_htheorem(ps)
b = hc.bulk  # the dH/dx = 0 tests on the bulk layers (entropy.ConstancyTest)
lo, hi = b.slope_ci
print(f"dH/dx = {b.slope:+.4f} +- {b.slope_err:.4f} per diameter (interval [{lo:+.4f}, "
      f"{hi:+.4f}]), constancy chi^2 p = {b.pvalue:.2f} over {b.x.size} layers")

fig, ax = plt.subplots(figsize=(5, 3.6))
plot.layer_entropy(le, ax=ax)
fig.tight_layout()
fig.savefig(out, dpi=90)
