"""Configuration: the shipped design, user files merged over it, validation."""

from .errors import ConfigError, read_input_text
from .loader import (Params, assumptions, config_hash, default_params, did_you_mean, known_keys,
                     load_config, load_policy, parse_override)
from .domains import (DOMAINS, LIMITS, MAX_DELAY_SAMPLES, MAX_GRID_POINTS, MAX_SIM_STEPS, RULES, Domain, Rule,
                      check_size, domain_table_markdown)

__all__ = ["ConfigError", "Params", "assumptions", "config_hash", "default_params",
           "did_you_mean", "known_keys", "load_config", "load_policy", "parse_override", "read_input_text",
           "DOMAINS", "LIMITS", "MAX_DELAY_SAMPLES", "MAX_GRID_POINTS", "MAX_SIM_STEPS", "RULES", "Domain",
           "Rule", "check_size", "domain_table_markdown"]
