"""The layers of the package, lowest first: a module may import its own layer and the layers
below it, never one above (checked, function-local imports included, by
``tests/test_import_graph.py``).

Each layer names module prefixes; a module belongs to the layer of its longest matching
prefix (``gate.checks`` is a check the results assemble, ``gate`` itself -- the gate run
over a results document -- sits above the results).  ``__main__`` modules are entry points:
they sit with the command line whatever package they are in.

base
    configuration, errors, file output, progress, the records of the results document.
models, sim
    the loop models and their catalogue; the reference implementation of the controller.
analysis
    the analyses: they compute and return records, import no matplotlib and print nothing.
checks
    what is decided from the analyses: validation against the reference implementation, the
    claims, falsification, the gate's checks and the admissible gains.
results, gate, study
    the results document assembled; the gate over it; the sensitivity study of the gate.
figures, report
    drawings of records; the report and the sign-off.
faces
    the command line (the only code that prints a command's output), the Python API, the
    package's face and the generated reference.
"""

from __future__ import annotations

__all__ = ["LAYERS", "layer_of"]

#: (layer, module prefixes relative to ``windrower_verify``), lowest first.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("version", "textwrap_words", "progress", "reproducibility", "document", "certcheck", "specs",
              "environment", "outputs", "config", "scaleout", "cache")),
    ("models", ("models", "catalogue")),
    ("sim", ("sim",)),
    ("analysis", ("analysis",)),
    ("checks", ("validation", "claims", "falsify", "results_schema", "gate.records", "gate.blame",
                "gate.checks", "gate.waivers", "gate.drift", "admissible", "figure_data")),
    ("results", ("results",)),
    ("gate", ("gate",)),
    ("study", ("sensitivity",)),
    ("figures", ("figures",)),
    ("report", ("report", "summary")),
    ("faces", ("", "__main__", "gate.__main__", "api", "cli", "reference", "falsify.command", "layers")),
)


def layer_of(module: str) -> tuple[int, str]:
    """The (rank, name) of the layer a module (``windrower_verify.X`` or ``X``) belongs to.

    Parameters
    ----------
    module : str
        A dotted module name inside the package.

    Returns
    -------
    tuple of (int, str)
        The layer's rank (0 the lowest) and name.

    Raises
    ------
    KeyError
        When no layer names a prefix of the module.
    """
    rel = module[len("windrower_verify"):].lstrip(".") if module.startswith("windrower_verify") else module
    best = None
    for rank, (name, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if rel == p or (p and rel.startswith(p + ".")) or (p == "" and rel == ""):
                if best is None or len(p) > best[0]:
                    best = (len(p), rank, name)
    if best is None:
        raise KeyError(f"no layer of windrower_verify.layers.LAYERS holds the module {module!r}")
    return best[1], best[2]
