"""The project's own exceptions.

Every error that impplan raises on purpose derives from :class:`ImpplanError`.
Each subclass builds its message from the offending value, so that the command
line can print it as one line: ``Error: <what> (<value>); <what to do>``.
"""

from __future__ import annotations

from pathlib import Path


class ImpplanError(Exception):
    """Root of impplan's errors.

    Args:
        what: What is wrong, e.g. ``"topic not found"``.
        value: The offending value, shown in parentheses.
        hint: What the user can do about it.
        path: The file the problem is in, shown first.
    """

    exit_code = 2
    max_value_chars: int | None = None
    """The longest value shown (None: all of it)."""

    def __init__(
        self,
        what: str,
        *,
        value: object = None,
        hint: str | None = None,
        path: str | Path | None = None,
    ) -> None:
        self.what = what
        self.value = value
        self.hint = hint
        self.path = None if path is None else str(path)
        self.context: list[str] = []
        super().__init__(self.message)

    @property
    def message(self) -> str:
        """The one-line message, without the ``Error:`` prefix."""
        text = f"{self.path}: {self.what}" if self.path else self.what
        if self.value is not None:
            text += f" ({_shortened(str(self.value), self.max_value_chars)})"
        if self.hint:
            text += f"; {self.hint}"
        text += "".join(f". Note: {note}" for note in self.context)
        return " ".join(text.split())

    def add_context(self, note: str) -> None:
        """Add what may be behind the error (e.g. that a log was not read whole), told after
        the message as ``. Note: ...``; once, and not when the message says it already."""
        if note not in self.context and note not in self.message:
            self.context.append(note)
            self.args = (self.message,)


class InputError(ImpplanError):
    """Bad input from the user: a file, an option or a value."""

    max_value_chars = 400  # a value of a million numbers is no message


def _shortened(text: str, most: int | None) -> str:
    """``text``, or its start and how long it is when longer than ``most`` characters."""
    if most is None or len(text) <= most:
        return text
    return f"{text[:most]}... ({len(text):,} characters in all)"


class LogError(InputError):
    """A log that cannot be read: missing, not a log, truncated or corrupt."""


class SignalError(InputError):
    """A signal that cannot be extracted from a log: missing topic, wrong type, bad values."""


class ConfigError(InputError):
    """A bad profile, configuration, bounds, limits or schedule file or value."""


class OutputExistsError(InputError):
    """An output exists already and ``--force`` was not given."""

    def __init__(self, path: str | Path) -> None:
        super().__init__("output exists", path=path, hint="pass --force to overwrite it")


class CheckFailed(ImpplanError):
    """A verification or regression check did not pass (exit code 1)."""

    exit_code = 1
