"""windrower_verify: stability and design verification of the Foster et al. (2005)
windrower cascade velocity controller."""

__version__ = "0.2.0"
