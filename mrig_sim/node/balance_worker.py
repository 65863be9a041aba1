"""The ``~/balance`` worker process: one identification (:func:`identify_trims`) per run.

``python -m mrig_sim.node.balance_worker`` reads one pickled ``(params, start_trims)`` from
stdin and writes one pickled ``("ok", IdentifyResult.as_dict())`` or ``("error", text)`` to
stdout, then exits.  A process, not a thread, for the reason of :mod:`.rebuild`: the
identification is seconds of Python, and a thread would hold the GIL against the publishing
timer.  It runs at nice 19 and dies with the node (the rebuild worker's helpers).  No rclpy.
"""

from __future__ import annotations

import pickle
import sys


def worker_main() -> int:
    import signal  # noqa: PLC0415

    from .rebuild import _die_with_parent, _lower_priority  # noqa: PLC0415

    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the node ends us (EOF / kill)
    _lower_priority()
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr            # stray prints must not corrupt the reply
    try:
        params, start_trims = pickle.load(stdin)
        from mrig_sim.sensor.calibration import identify_trims  # noqa: PLC0415

        reply = ("ok", identify_trims(params, start_trims=start_trims).as_dict())
    except Exception as exc:  # noqa: BLE001
        reply = ("error", f"{type(exc).__name__}: {exc}")
    stdout.write(pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))
    stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(worker_main())
