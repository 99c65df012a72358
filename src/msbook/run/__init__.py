"""Running at scale and from the shell.

Resumable chunked runs (``msbook reproduce``), their chunk store, sharding and
compilation cache, the benchmark, the real-series run and the command line. A module is an attribute
(``msbook.run.reproduce``), imported on first use.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(
    __name__,
    submodules=[
        "reproduce",
        "chunk_store",
        "sharding",
        "compilation_cache",
        "bench",
        "real_series",
        "cli",
    ],
)
