"""Environment of the processes that solve (no heavy imports here: ``__main__`` reads it before numpy)."""

# one BLAS/OpenMP thread per solving process: one IPOPT per core, and the same floating-point sums in a
# serial run as in the Dask workers (so both build the same library bit for bit)
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
