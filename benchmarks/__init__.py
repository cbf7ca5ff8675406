"""hgrain benchmarks: ``python -m benchmarks.<name>`` from the root of a checkout (they are not
installed).  They sit on top of the library: they import packing, forces, stats, entropy and hgrain,
and nothing installed imports them.  Each prints a table with the machine, versions, date and
command, and puts accuracy beside every time.  Results are collected in BENCHMARKS.md."""
