"""Say so when hoseprint's numba kernels are being compiled (a cold cache).

The first run on a machine compiles the kernels (about 15 s); later runs load them from
numba's on-disk cache. numba fires a ``numba:compile`` event only when a function really is
compiled (after a cache miss), so listening to it tells a cold cache from a warm one exactly.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO

__all__ = ["announce_compilation"]

MESSAGE = (
    "hoseprint: compiling the numerical kernels for this machine "
    "(about 15 s, once; later runs load them from numba's cache)"
)


def announce_compilation(
    stream: TextIO | None = None, message: str = MESSAGE, package: str = "hoseprint"
) -> Any:
    """Print ``message`` once on ``stream`` (stderr) when a ``package`` kernel is compiled.

    Returns the installed listener (pass it to ``numba.core.event.unregister(
    "numba:compile", listener)`` to remove it). Nothing is printed when every kernel loads
    from the cache.
    """
    from numba.core import event

    class _Once(event.Listener):
        said = False

        def on_start(self, ev: Any) -> None:
            if self.said:
                return
            dispatcher = (ev.data or {}).get("dispatcher")
            module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
            if module == package or module.startswith(package + "."):
                self.said = True
                print(message, file=stream if stream is not None else sys.stderr, flush=True)

        def on_end(self, ev: Any) -> None:
            pass

    listener = _Once()
    event.register("numba:compile", listener)
    return listener
