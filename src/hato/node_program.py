"""``python -m hato.node_program MODULE [ARGS...]``: run a node module as a program (as
``python -m MODULE ARGS...`` does) that stops cleanly on SIGTERM or Ctrl-C from its first
instant.

A node module's own handlers (:func:`hato.graph.run_node`) exist only once its imports (DDS,
torch, MuJoCo: seconds on a busy machine) are done. Here they are installed before those imports,
so a stop that arrives meanwhile ends the program at once with status 0 instead of killing it
(or, held back by :func:`hato.stop_signals.stop_signals_held`, making it wait for the imports).
``hato up`` starts its nodes this way.
"""

from __future__ import annotations

import runpy
import sys

from hato import stop_signals


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        print("usage: python -m hato.node_program MODULE [ARGS...]", file=sys.stderr)
        return 2
    sys.argv = argv
    try:
        stop_signals.install_stop_handlers()  # a held-back stop is raised right here
        runpy.run_module(argv[0], run_name="__main__", alter_sys=True)
    except KeyboardInterrupt:
        if stop_signals.node_took_over():
            raise  # the node's own cleanup was interrupted (a second Ctrl-C): say so
        return 0  # stopped before the node existed: nothing to clean up
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
