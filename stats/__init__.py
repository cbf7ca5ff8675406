"""stats: force statistics, grain states and the per-layer H estimator (array level).

See DESIGN.md, "Grain state g and the Cartesian loads" and "H per layer".
"""
