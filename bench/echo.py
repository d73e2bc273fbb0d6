"""The peer of the detection → stop latency: a bare Zenoh echo in its own process.

`python -m bench.echo --connect EP --size N` answers every sample on `bench/ping` with
an N-byte sample on `bench/pong`, straight from Zenoh's callback thread: the shortest
path a message can take out of one process and back on this machine.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

import zenoh

from virgort.config import ZenohConfig
from virgort.transport.session import open_session

PING, PONG = "bench/ping", "bench/pong"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True)
    p.add_argument("--size", type=int, required=True, help="reply payload size, bytes")
    args = p.parse_args()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    zc = ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(args.connect,),
                     multicast_scouting=False)
    reply = b"x" * args.size
    session = open_session(zc)
    try:
        # The same QoS as the runtime's wheel publisher.
        pub = session.declare_publisher(PONG, express=True,
                                        congestion_control=zenoh.CongestionControl.DROP)
        sub = session.declare_subscriber(PING, lambda _s: pub.put(reply))
        sys.stderr.write("echo: up\n")
        sys.stderr.flush()
        stop.wait(600)  # bounded: a forgotten echo ends by itself
        sub.undeclare()
        pub.undeclare()
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
