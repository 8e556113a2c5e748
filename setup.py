"""The two folders of the checkout that install inside the package: ``aircraft/`` (the
profiles) as ``fdm_explorer.aircraft`` and ``data/`` (the shipped agents) as
``fdm_explorer.data``. Every package and data folder under ``fdm_explorer/`` is found
here too (pyproject cannot map folders outside it into a found tree)."""

from setuptools import find_namespace_packages, setup

# namespace packages too: scenarios/ and learning/hyperparams/ are folders of TOML files
setup(
    packages=[
        *find_namespace_packages(
            include=["fdm_explorer", "fdm_explorer.*"], exclude=["*.__pycache__"]
        ),
        "fdm_explorer.aircraft",
        "fdm_explorer.data",
    ],
    package_dir={"fdm_explorer.aircraft": "aircraft", "fdm_explorer.data": "data"},
)
