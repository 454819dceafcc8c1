"""The ``geardyn`` command line (:mod:`geardyn.cli.main`), one module per subcommand."""
