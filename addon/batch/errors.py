"""The batch command's input error (exit status 1), apart from ``job`` so that the modules ``job`` uses raise it
too (``args.BatchUsageError`` is the usage error, exit status 2)."""

__all__ = ["InputError"]


class InputError(RuntimeError):
    """An input file cannot be used (exit status 1); the message names the file and the fix."""
