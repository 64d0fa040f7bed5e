"""Leaf utilities with no knowledge of robots or controllers: atomic writes, JSON, text tables."""
