"""Running at scale and from the shell.

Resumable chunked runs (``msbook reproduce``), their chunk store, sharding and
compilation cache, the real-series run and the command line. A module is an attribute
(``msbook.run.reproduce``), imported on first use. The benchmark, ``benchmarks/bench.py``
(``make bench``), lies beside the package.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submodules=[
        "reproduce",
        "chunk_store",
        "sharding",
        "compilation_cache",
        "real_series",
        "cli",
    ],
)
