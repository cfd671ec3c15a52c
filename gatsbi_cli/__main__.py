"""``python -m gatsbi_cli``: the same command line as ``gatsbi``."""

from gatsbi_cli.cli.main import main

main()
