"""How many threads the compiled loops use."""
import os

from .messages import plain


def resolve_threads(n_threads=None):
    """``n_threads`` if given, else $SPHBC_NUM_THREADS, else the number of CPUs; at least 1."""
    if n_threads is None:
        n_threads = int(os.environ.get("SPHBC_NUM_THREADS", os.cpu_count() or 1))
    if int(n_threads) != n_threads or n_threads < 1:
        raise ValueError(f"n_threads={plain(n_threads)} must be a positive integer")
    return int(n_threads)
