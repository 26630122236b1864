"""A viewer that connects to a live run, subscribes, and then stops reading: the worst viewer a run
can have (`motioncard bench --live` and the live-view tests use it).

It speaks the Foxglove WebSocket protocol with the ``websockets`` package: the handshake (subprotocol
``foxglove.sdk.v1``), ``serverInfo`` and ``advertise`` read, one ``subscribe`` for the channels asked
for, then no read for ``stall_s`` seconds. ``websockets`` stops reading the socket once a few frames
are buffered (``max_queue``), so the kernel's buffers fill and the server must queue or drop.

    python -m motioncard.viewer.stalled ws://127.0.0.1:8765 --stall-s 10 [--topics all] [--connect-s 30]

It prints one JSON line when subscribed ({"subscribed": [topics]}) and one when done ({"stalled_s":
..., "closed_by_server": bool}); exit 1 if it could not connect and subscribe within --connect-s.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def _subscribe(ws, topics: set[str] | None, deadline: float) -> list[str]:
    """Read up to the ``advertise``; subscribe to its channels in ``topics`` (None: all); their topics."""
    channels: list[dict] = []
    while not channels:
        msg = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(msg, str):
            op = json.loads(msg)
            if op.get("op") == "advertise":
                channels = [c for c in op["channels"] if topics is None or c["topic"] in topics]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i + 1, "channelId": c["id"]}
                                                             for i, c in enumerate(channels)]}))
    return [c["topic"] for c in channels]


def run_viewer(url: str, topics: set[str] | None, connect_s: float, stall_s: float,
               on_subscribed=lambda topics: None) -> dict:
    """Connect (retried for up to ``connect_s``: refused until the server binds), subscribe, call
    ``on_subscribed(topics)``, read nothing for ``stall_s``, close. Returns what happened."""
    from websockets.sync.client import connect
    deadline = time.monotonic() + connect_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            with connect(url, subprotocols=SUBPROTOCOLS, max_queue=(4, 1), open_timeout=5, close_timeout=1) as ws:
                subscribed = _subscribe(ws, topics, deadline)
                on_subscribed(subscribed)
                t0 = time.monotonic()
                time.sleep(stall_s)
                closed = ws.protocol.state.name in ("CLOSING", "CLOSED")
                return {"subscribed": subscribed, "stalled_s": time.monotonic() - t0, "closed_by_server": closed}
        except Exception as exc:          # refused until the server binds, the handshake refused, or the server gone
            last = exc
        time.sleep(0.1)
    raise ConnectionError(f"{url}: no live server answered within {connect_s:g} s ({last})")


def main(argv: list[str] | None = None) -> int:
    """Run the stalled viewer with ``argv`` (None: the process's); its exit status."""
    p = argparse.ArgumentParser(prog="python -m motioncard.viewer.stalled", description=__doc__.split("\n\n")[0])
    p.add_argument("url")
    p.add_argument("--stall-s", type=float, default=10.0, help="how long to read nothing (default 10)")
    p.add_argument("--topics", default="all", help="comma-separated topics, or all (default)")
    p.add_argument("--connect-s", type=float, default=30.0, help="how long to try to connect (default 30)")
    args = p.parse_args(argv)
    topics = None if args.topics == "all" else set(args.topics.split(","))
    try:
        done = run_viewer(args.url, topics, args.connect_s, args.stall_s,
                          lambda subscribed: print(json.dumps({"subscribed": subscribed}), flush=True))
    except ConnectionError as exc:
        print(f"stalled_viewer: {exc}", file=sys.stderr)
        return 1
    print(json.dumps({"stalled_s": done["stalled_s"], "closed_by_server": done["closed_by_server"]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
