"""Dataset readers behind the ``Sequence`` protocol, a registry, and format detection."""

from .registry import FORMATS, guess_format, open_sequence, register_format

__all__ = ["FORMATS", "guess_format", "open_sequence", "register_format"]
