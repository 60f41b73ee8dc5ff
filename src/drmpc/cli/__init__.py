"""The command line: one module per command group and the helpers they share."""

from __future__ import annotations

from .app import build_parser, main

__all__ = ["build_parser", "main"]
