"""hgrain benchmarks: ``python -m benchmarks.<name>`` or ``hgrain bench <name>`` from the
repository root.  Each prints a table with the machine, versions, date and command, and puts
accuracy beside every time.  Results are collected in BENCHMARKS.md."""
