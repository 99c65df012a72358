"""Running at scale and from the shell.

Resumable chunked runs (``msbook reproduce``), their chunk store, sharding and
compilation cache, the benchmark, the real-series run and the command line. Import a module by name
(``from msbook.run import reproduce``).
"""

__all__ = [
    "reproduce",
    "chunk_store",
    "sharding",
    "compilation_cache",
    "bench",
    "real_series",
    "cli",
]
