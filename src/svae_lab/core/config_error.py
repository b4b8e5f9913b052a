"""The error of a bad config, apart from `svae_lab.core.config` so that what runs on the robot (the
bundle reader, `svae_lab.predict`) can raise and catch it without importing OmegaConf."""


class ConfigError(ValueError):
    """A config failed validation; the message names the file (if any) and the key."""
