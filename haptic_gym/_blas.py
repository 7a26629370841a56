"""Small linear algebra on one BLAS thread, scoped to the call that does it.

An episode start discretises its plant and tabulates its friction transitions: a few stacked
``scipy.linalg.expm`` calls on matrices of size 6 to 9, each a few dozen BLAS and LAPACK calls.
OpenBLAS wakes its thread pool for them; on a machine whose cores are busy (several training
seeds side by side, ``SubprocVecEnv``), each wake-up waits for a core, and a reset that takes
2 ms alone takes hundreds of milliseconds. Matrices this small gain nothing from threads, so
:func:`one_blas_thread` runs them on the calling thread.

Nothing is set at import and nothing stays set: the limit is threadpoolctl's context manager,
entered around the call and restored on exit (the controller, which lists the loaded BLAS
libraries, is made once, at the first call). The limit is process-wide while it is held, as
every BLAS library's thread count is: another Python thread's BLAS call made during an episode
start also runs on one thread for those microseconds.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

__all__ = ["one_blas_thread"]

_controller = None
_lock = threading.Lock()


def _blas_controller():
    """threadpoolctl's controller of the BLAS libraries loaded now (made at the first call:
    every caller has imported NumPy and SciPy by then)."""
    global _controller
    with _lock:
        if _controller is None:
            from threadpoolctl import ThreadpoolController

            _controller = ThreadpoolController()
        return _controller


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block's BLAS calls on the calling thread, restoring every library's thread
    count on exit (about 16 us to enter and leave)."""
    with _blas_controller().limit(limits=1, user_api="blas"):
        yield
