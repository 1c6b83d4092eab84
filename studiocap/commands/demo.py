"""``studiocap demo``: not yet available (placeholder until its issue lands)."""

from __future__ import annotations

import argparse

from ._common import not_yet_available

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("demo", help="(not yet available)", description="Not yet available.")
    return p


def run(args: argparse.Namespace) -> int:
    return not_yet_available(args)
