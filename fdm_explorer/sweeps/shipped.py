"""The sweep files that ship with the package (``fdm_explorer/sweeps/presets/``), found by
name: ``fdm-explorer sweep paper`` is ``fdm-explorer sweep .../presets/paper.toml``."""

from __future__ import annotations

from pathlib import Path

#: The sweep files that ship with the package, by name (``fdm-explorer sweep paper``).
PRESETS = Path(__file__).with_name("presets")


def sweep_file(source: str | Path) -> Path:
    """The sweep file ``source`` names: a path to a ``.toml`` file, or the name of one of
    :data:`PRESETS`; a one-line ``ValueError`` naming the shipped ones otherwise."""
    path = Path(source)
    if path.suffix != ".toml" and not path.exists():
        path = PRESETS / f"{source}.toml"
        if not path.is_file():
            known = ", ".join(sorted(p.stem for p in PRESETS.glob("*.toml")))
            raise ValueError(f"sweep {str(source)!r}: no such file or preset (shipped: {known})")
    return path
