"""Flight primitives every layer above shares: frames and conversions (``geometry``),
the one acceleration-command layer (``command``: action -> overload-limited acceleration)
and the numba switch (``jit``). Pure and batched; imports only :mod:`fdm_explorer.config`.
"""
