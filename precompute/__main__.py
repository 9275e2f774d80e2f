"""``python -m precompute``: see :mod:`precompute.cli`.

Before numpy and casadi load, BLAS/OpenMP get one thread each, as in the Dask workers
(:data:`precompute._env.SINGLE_THREAD_ENV`): a serial run then computes bit for bit what a cluster
computes, and no IPOPT competes with its own BLAS threads. A value already in the environment is kept.
"""

import os

from precompute._env import SINGLE_THREAD_ENV

for _name, _value in SINGLE_THREAD_ENV.items():
    os.environ.setdefault(_name, _value)

from precompute.cli import main  # noqa: E402  (after the environment is set)

__all__ = ["main"]

if __name__ == "__main__":  # guarded: Dask's spawned workers import this module as __mp_main__
    _status = main()
    if _status == 0:  # published (or up to date): a signal while the interpreter exits must not turn it into 143
        import signal

        for _sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(_sig, signal.SIG_IGN)
    raise SystemExit(_status)
