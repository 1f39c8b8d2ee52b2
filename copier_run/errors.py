"""The one error type that the CLI turns into a single line and a non-zero exit."""


class ConfigError(ValueError):
    """A bad value for a config key: names the key, the value and why."""

    def __init__(self, key: str, value: object, why: str):
        self.key, self.value, self.why = key, value, why
        super().__init__(f"{key}={value}: {why}" if value is not None else f"{key}: {why}")
