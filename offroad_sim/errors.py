"""Error types shared by every layer."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input (a file, field, flag or keyword); the message names it and what is allowed.

    The CLI turns it into exit code 2; any other exception is a failure (exit code 1).
    """
