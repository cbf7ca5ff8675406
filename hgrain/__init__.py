"""hgrain: the command line of the hgrain toolkit (``hgrain --help``).

The physics lives in the libraries ``packing``, ``forces``, ``stats`` and ``entropy``; this package
only parses arguments, calls them, and prints.
"""

__version__ = "0.1.0"
