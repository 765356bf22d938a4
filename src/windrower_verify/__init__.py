"""windrower_verify: stability and design verification of the Foster et al. (2005)
windrower cascade velocity controller."""

from .version import __version__

__all__ = ["__version__", "analyze", "load_results", "gate", "Results", "LoopRecord", "GateReport", "CheckRecord"]


def analyze(config=None, *, overrides=(), scope="full"):
    """Every analysis of the suite: :func:`windrower_verify.api.analyze`."""
    from .api import analyze as _analyze
    return _analyze(config, overrides=overrides, scope=scope)


def load_results(path):
    """A results document as a record: :func:`windrower_verify.api.load_results`."""
    from .api import load_results as _load
    return _load(path)


def __getattr__(name):
    # ``windrower_verify.gate`` is the gate package, callable as the API's function
    # (``wv.gate(results, policy=None)``: windrower_verify.gate._GateModule)
    if name == "gate":
        import importlib
        return importlib.import_module(".gate", __name__)
    # the record types, loaded with the API on first use (``import windrower_verify`` stays
    # light: the command line's --help must not import the numerical stack)
    if name in ("Results", "LoopRecord", "GateReport", "CheckRecord"):
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
