"""The error types that the CLI turns into a single line and an exit code (no traceback)."""


class RunError(Exception):
    """A run that cannot start as asked: its folder is in use, or a value is refused (exit 2)."""

    exit_code = 2


class ConfigError(RunError, ValueError):
    """A bad value for a config key: names the key, the value and why."""

    def __init__(self, key: str, value: object, why: str):
        self.key, self.value, self.why = key, value, why
        super().__init__(f"{key}={value}: {why}" if value is not None else f"{key}: {why}")


class DamagedError(RunError):
    """Records or caches on disk that cannot be trusted (a damaged CSV, solution, checkpoint, graph or
    map): the message names the file and what to do. Exit 1: the input was fine, the state is not."""

    exit_code = 1
