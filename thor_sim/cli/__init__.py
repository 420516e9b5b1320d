"""The ``thor-sim`` command line: one entry point with subcommands; it wires the packages
together and nothing imports it."""
