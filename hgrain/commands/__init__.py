"""One module per ``hgrain`` subcommand; see :mod:`hgrain.cli`."""
