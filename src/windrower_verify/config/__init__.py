"""Configuration: the shipped paper design, user files merged over it, validation."""

from .loader import (ConfigError, Params, assumptions, config_hash, default_params,
                     did_you_mean, known_keys, load_config, parse_override)

__all__ = ["ConfigError", "Params", "assumptions", "config_hash", "default_params",
           "did_you_mean", "known_keys", "load_config", "parse_override"]
