"""Linear models of the paper's loops (python-control objects)."""
