"""Ground tools on the simulation's samples: telemetry samples (``telemetry``), live
pacing (``live``), the command-line glue (``tools``), Tacview ACMI (``acmi``) and the
MAVLink vehicle (``mavlink``).
"""
