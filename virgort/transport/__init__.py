"""Zenoh transport: key layout, payload codecs, sessions, plant adapter, commands."""
