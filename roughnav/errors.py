"""User-facing errors: one line that names the bad value and what is allowed."""


class RoughnavError(ValueError):
    """A bad input (file, key, flag or value); the CLI prints it on one line and exits 2."""
