"""The problem both methods solve: units, case, EOS, probes, run records."""
import os as _os
import sys as _sys


def _check_thread_environment():
    """NUMBA_NUM_THREADS is read when Numba is first imported (by impact/eos.py): a value that is
    not a whole number > 0 is one line and exit 2 here, before that import raises a traceback
    (0) or is ignored with a warning (text)."""
    value = _os.environ.get("NUMBA_NUM_THREADS")
    if value is None or (value.strip().isdigit() and int(value) > 0):
        return
    print(f"error: environment variable NUMBA_NUM_THREADS has value {value!r}; allowed: a whole number > 0, "
          "or unset (one thread per core)", file=_sys.stderr)
    raise SystemExit(2)


_check_thread_environment()


def _key_kernel_cache():
    from .kernel_cache import use_keyed_cache
    use_keyed_cache()


_key_kernel_cache()
