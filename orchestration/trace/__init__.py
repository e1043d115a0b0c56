"""Reading MCAP traces and the tools on them (info, export, diff, plot)."""

from forklift_cosim.orchestration.trace.reader import Trace, TraceError

__all__ = ["Trace", "TraceError"]
