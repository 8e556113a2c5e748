"""The RL Zoo's scripts with the ids registered: ``python -m fdm_explorer.zoo SCRIPT ARGS``
runs ``python -m rl_zoo3.SCRIPT ARGS`` after ``import fdm_explorer``.

``rl_zoo3.train`` and ``rl_zoo3.enjoy`` take ``--gym-packages fdm_explorer`` for that;
``rl_zoo3.record_video`` (2.9.2) has no such option and cannot find the ids without this
(docs/zoo.md)::

    python -m fdm_explorer.zoo record_video --algo sac --env fdm_explorer/Explorer-v0 \\
        -f logs --exp-id 1 -n 1000 -o videos
"""

from __future__ import annotations

import runpy
import sys

import fdm_explorer  # noqa: F401  (registers the ids)

#: The Zoo's scripts this runs.
SCRIPTS = ("train", "enjoy", "record_video", "record_training")


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] not in SCRIPTS:
        print(
            f"usage: python -m fdm_explorer.zoo {{{','.join(SCRIPTS)}}} ARGS (the RL Zoo's "
            "script of that name, with the fdm_explorer ids registered)",
            file=sys.stderr,
        )
        return 2
    try:
        import rl_zoo3  # noqa: F401
    except ImportError as exc:
        print(
            f"fdm_explorer.zoo: the RL Zoo is not installed ({exc}): pip install rl-zoo3",
            file=sys.stderr,
        )
        return 2
    sys.argv = [f"rl_zoo3.{args[0]}", *args[1:]]
    runpy.run_module(f"rl_zoo3.{args[0]}", run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
