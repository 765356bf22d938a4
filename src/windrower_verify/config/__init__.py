"""Configuration: the shipped design, user files merged over it, validation.

The domain declaration (:mod:`windrower_verify.config.domains`: ``DOMAINS``, ``RULES``,
the ``MAX_*`` limits, ``check_size``, ``domain_table_markdown``) is importable from here
too; it is loaded on first use.
"""

from .errors import ConfigError, read_input_text
from .loader import (Params, assumptions, config_hash, default_params, did_you_mean, differences_from_shipped,
                     known_keys,
                     load_config, load_policy, parse_override)

_FROM_DOMAINS = ("DOMAINS", "LIMITS", "MAX_DELAY_SAMPLES", "MAX_GRID_POINTS", "MAX_SIM_STEPS", "RULES", "Domain",
                 "Rule", "check_size", "domain_table_markdown")

__all__ = ["ConfigError", "Params", "assumptions", "config_hash", "default_params", "differences_from_shipped",
           "did_you_mean", "known_keys", "load_config", "load_policy", "parse_override", "read_input_text",
           *_FROM_DOMAINS]


def __getattr__(name: str):
    if name in _FROM_DOMAINS:
        from . import domains
        return getattr(domains, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
