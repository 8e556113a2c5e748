"""The steps that make the shipped data and the docs' tables, each a module run from the
checkout's root as ``python -m fdm_explorer.studies.<name>`` (it writes into that
checkout); :data:`fdm_explorer.reports.regenerate.STEPS` runs those that make data/."""
