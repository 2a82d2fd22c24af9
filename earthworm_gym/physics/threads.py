"""The Numba threading layer of the parallel kernels: a fork-safe one.

Numba's default on Linux is GNU OpenMP, which cannot survive ``fork()`` once its thread
pool has run: a process that stepped a vector environment and then forks workers
(Gymnasium's ``AsyncVectorEnv``, stable-baselines3's ``SubprocVecEnv`` with the ``fork``
start method, ``multiprocessing`` pools) would abort in the children. Importing
``earthworm_gym`` therefore asks Numba for its ``"forksafe"`` layer (TBB where the ``tbb``
package is installed, else Numba's own ``workqueue``) unless the user chose a layer,
through the ``NUMBA_THREADING_LAYER`` environment variable or ``numba.config``, or a
parallel kernel already chose one. The layer does not change results: every robot is
computed by one thread, whatever the layer. The ``workqueue`` layer runs one parallel
kernel at a time per process: call the vector environments from one thread at a time.
"""

from __future__ import annotations

import os

import numba

__all__ = ["FORKSAFE", "select_forksafe_layer"]

#: The threading-layer request made on import.
FORKSAFE = "forksafe"


def select_forksafe_layer() -> str:
    """Request Numba's fork-safe threading layer unless one was chosen; returns the request
    in force (``numba.config.THREADING_LAYER``)."""
    if "NUMBA_THREADING_LAYER" not in os.environ and numba.config.THREADING_LAYER == "default":
        numba.config.THREADING_LAYER = FORKSAFE
    return str(numba.config.THREADING_LAYER)


select_forksafe_layer()
