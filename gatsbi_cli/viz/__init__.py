"""Pictures of the report (matplotlib, headless). Import :mod:`gatsbi_cli.viz.pictures` lazily."""
