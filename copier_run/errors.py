"""The error types that the CLI turns into a single line and exit code 2."""


class RunError(Exception):
    """A run that cannot start as asked: its folder is in use, or its records are damaged."""


class ConfigError(RunError, ValueError):
    """A bad value for a config key: names the key, the value and why."""

    def __init__(self, key: str, value: object, why: str):
        self.key, self.value, self.why = key, value, why
        super().__init__(f"{key}={value}: {why}" if value is not None else f"{key}: {why}")
