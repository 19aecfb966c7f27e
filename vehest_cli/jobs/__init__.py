"""The commands' work, one module per job, between the CLI (which parses and prints) and the
pipeline: ``configs`` (the config a command runs with), ``estimate`` (a log in, outputs out),
``classify`` (terrain alone), ``calibrate`` (calibrate-longitudinal's I/O)."""
