"""Builders of the add-on's node trees (the diffable source of truth for what artists get)."""
