"""The ``hato`` command line."""
