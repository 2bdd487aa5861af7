"""Warm the caches once, e.g. from an install script, so the first `gaitpref candidates`
is as fast as every later one: `python -m gaitpref.language.prepare`.

It exports the embedding model to ONNX (the slow part, ~10 s, imports torch) and embeds the
behaviour library; both land under the cache dir ($GAITPREF_CACHE_DIR or the user cache)."""

from __future__ import annotations

import sys
import time


def prepare() -> str:
    from gaitpref.language.embedder import OnnxEmbedder
    from gaitpref.language.library import default_library_bytes, parse_library

    start = time.perf_counter()
    embedder = OnnxEmbedder().load()
    parse_library(default_library_bytes()).embeddings(embedder)  # fresh: writes the disk cache
    return f"embedding model ready at {embedder.onnx_path} ({time.perf_counter() - start:.1f} s)"


def main() -> int:
    from gaitpref.errors import GaitprefError

    try:
        print(prepare())
    except GaitprefError as exc:
        print(f"gaitpref prepare: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
