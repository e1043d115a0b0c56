"""forklift-cosim: FMI co-simulation of a forklift's motion-control cascade.

The source folders plant/, controllers/, fmus/ and orchestration/ are mapped into
this namespace by pyproject.toml (forklift_cosim.plant, ...).
"""

__version__ = "0.1.0"
