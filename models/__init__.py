"""Shared data types and learned models: skeleton format, audio features, datasets, metrics, A2B."""

from models.errors import ViolinistError

__all__ = ["ViolinistError"]
