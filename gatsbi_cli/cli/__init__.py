"""Command-line interface: one thin module per subcommand (parse, validate, call, print)."""
