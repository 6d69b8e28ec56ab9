"""User-facing errors: one line that names the bad value and what is allowed."""


class RoughnavError(ValueError):
    """A bad input (file, key, flag or value); the CLI prints it on one line and exits 2."""


class Interrupted(Exception):  # noqa: N818 - what the user did, not an error of theirs
    """A study run stopped by Ctrl-C or SIGTERM: what was stored stays, and a rerun resumes."""

    def __init__(self, stored: int, total: int, running: list[str]) -> None:
        self.stored, self.total, self.running = stored, total, running
        super().__init__(f"interrupted: {stored} of {total} units stored, rerun to resume")
