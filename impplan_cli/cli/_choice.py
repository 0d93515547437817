"""Choices that suggest the closest name when a value is not one of them."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

import click


def did_you_mean(value: str, names: Iterable[str]) -> str:
    """`` Did you mean 'x'?`` for the closest of ``names`` to ``value``, or an empty text."""
    close = difflib.get_close_matches(value, list(names), n=1, cutoff=0.5)
    return f" Did you mean {close[0]!r}?" if close else ""


class Choice(click.Choice):  # type: ignore[type-arg]
    """:class:`click.Choice` whose error names the closest choice."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter as err:
            self.fail(err.message + did_you_mean(str(value), map(str, self.choices)), param, ctx)
