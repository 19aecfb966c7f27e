"""Readers, DBC decoding, channel mapping, alignment and TripTable files."""
