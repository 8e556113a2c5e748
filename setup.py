"""The two folders of the checkout that install inside the package: ``aircraft/`` (the
profiles) as ``fdm_explorer.aircraft`` and ``data/`` (the shipped agents) as
``fdm_explorer.data``; pyproject.toml's ``packages.find`` takes every package under
``fdm_explorer/``, and pyproject cannot map folders outside it into a found tree."""

from setuptools import find_packages, setup

setup(packages=[*find_packages(include=["fdm_explorer", "fdm_explorer.*"]),
                "fdm_explorer.aircraft", "fdm_explorer.data"],
      package_dir={"fdm_explorer.aircraft": "aircraft", "fdm_explorer.data": "data"})
