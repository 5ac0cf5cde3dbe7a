"""Psyonic Ability Hand: the serial protocol and the client that runs the link."""
