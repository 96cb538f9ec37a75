"""The ``collabslam`` command line: one small module per subcommand (see app.py)."""
