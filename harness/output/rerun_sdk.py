"""The Rerun SDK as the harness loads it: with its Rust log output off, unless RUST_LOG
asks for it.

rerun-sdk 0.41 sets up its Rust logger once, when its bindings are imported, from
RUST_LOG (default "warn"), and writes it to stderr. A recording that fails to write (a
full disk) printed three lines there (the file sink's ERROR, the encoder's WARN, the
recording stream's ERROR) next to the harness's own one-line error, which breaks the
command line's promise of one line. The harness finds such failures itself
(recording.py: the writer's exceptions, a watchdog, the file's footer) and reports
them, so RUST_LOG is set to "off" for the import only and then restored: a child
process (`rerun rrd verify`) gets the caller's environment. A RUST_LOG the caller set
(`RUST_LOG=warn unimoto run ...`) is kept and wins.

The harness imports Rerun only from here (recording.py writes, recording_read.py reads).
Where some other code imported rerun first, the logger is already set up as that import
left it.
"""

from __future__ import annotations

import os

_VAR = "RUST_LOG"
_CALLER_SET = _VAR in os.environ
os.environ.setdefault(_VAR, "off")
try:
    import rerun as rr
    import rerun.blueprint as rrb
    from rerun.chunk import Chunk, RrdReader
finally:
    if not _CALLER_SET:
        os.environ.pop(_VAR, None)

__all__ = ["Chunk", "RrdReader", "rr", "rrb"]
