"""The bundle-adjustment worker process (see :mod:`monoexplore.slam.ba_worker`).

Run as ``python -m monoexplore.slam.ba_server``: reads ``(problem, robust_c, max_nfev)``
pickles from stdin, writes :class:`BAResult` pickles to stdout; SIGUSR1 aborts the running
adjustment at its next iteration (a new keyframe has arrived). Not imported by the package.
"""

from __future__ import annotations

import pickle
import signal
import sys

from monoexplore.slam.bundle_adjust import bundle_adjust

_ABORT = [False]


def _on_abort(signum: int, frame: object) -> None:
    _ABORT[0] = True


def serve() -> None:
    signal.signal(signal.SIGUSR1, _on_abort)
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    while True:
        try:
            pb, robust_c, max_nfev = pickle.load(inp)
        except EOFError:
            return
        _ABORT[0] = False
        res = bundle_adjust(pb, robust_c, max_nfev, should_abort=lambda: _ABORT[0])
        pickle.dump(res, out, protocol=pickle.HIGHEST_PROTOCOL)
        out.flush()


if __name__ == "__main__":
    serve()
