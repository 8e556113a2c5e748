"""The steps that make the shipped data and the docs' tables, each a module run as
``python -m fdm_explorer.studies.<name>`` from the checkout's root (the commands of
:data:`fdm_explorer.reports.regenerate.STEPS`); they write into that checkout."""
