"""A fleet-wide e-stop: ten robots driving (one `virgort sim`, ten `virgort run`
processes on loopback), one query to `virgo/*/cmd/estop`. The reply lists all ten, and
every robot's wheel commands are at zero within 250 ms of the query (driving at 3 cm/s,
below the stability speed, an e-stop is an abrupt stop)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from tests.helpers import RELAX, Procs, ready
from virgort.transport import client, codec
from virgort.transport.keys import ROOT, robot_of

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

N = 10
IDS = [f"r{i + 1}" for i in range(N)]


def _scenario(path: Path) -> None:
    rows = []
    for i, rid in enumerate(IDS):  # 25 cm apart, side by side, all heading +x
        rows.append(f'[[robots]]\nid = "{rid}"\nx_m = 0.0\ny_m = {0.25 * i:.2f}\n'
                    f'heading_deg = 0.0\nwaypoints = [{{ x_m = 2.0, y_m = {0.25 * i:.2f} }}]\n')
    path.write_text('name = "fleet"\n' + "\n".join(rows) + "[sim]\nseed = 1\n")


def test_one_query_estops_ten_driving_robots_within_250_ms(tmp_path: Path) -> None:
    path = tmp_path / "fleet.toml"
    _scenario(path)
    p = Procs("r1", sim_args=["--scenario", str(path)])
    try:
        for rid in IDS[1:]:
            p.start(f"run-{rid}", ["run", "--robot", rid, *RELAX])
        for rid in IDS:
            ready(p, rid, timeout=60.0)
        lock = threading.Lock()
        sent: list[float] = []
        zero_at: dict[str, float] = {}

        def on_wheels(sample) -> None:  # Zenoh's thread
            rid = robot_of(str(sample.key_expr))
            cmd = codec.decode_wheels(sample.payload.to_bytes())
            now = time.monotonic()
            with lock:
                if sent and rid not in zero_at and cmd.left == 0.0 and cmd.right == 0.0:
                    zero_at[rid] = now

        with p.session() as s:
            sub = s.declare_subscriber(f"{ROOT}/*/drive/wheels", on_wheels)
            for i, rid in enumerate(IDS):
                client.data_or_raise(client.call(s, rid, "goto",
                                                 {"x_m": 2.0, "y_m": 0.25 * i}))
            deadline = time.monotonic() + 30
            moving: set[str] = set()
            while moving != set(IDS):  # every robot under way
                assert time.monotonic() < deadline, f"not all driving: {moving}"
                for rid in set(IDS) - moving:
                    st = client.data_or_raise(client.call(s, rid, "status"))
                    if st["pose"] and st["pose"]["v_mps"] > 0.02:
                        moving.add(rid)
                time.sleep(0.05)
            with lock:
                sent.append(time.monotonic())
            replies = client.call_fleet(s, "*", "estop", timeout_s=3.0)
            time.sleep(0.5)
            sub.undeclare()
        assert sorted(replies) == sorted(IDS), replies
        assert all(r["ok"] for r in replies.values()), replies
        late = {rid: round(zero_at[rid] - sent[0], 3) if rid in zero_at else None
                for rid in IDS}
        print(f"query → wheels at zero, s: {late}")
        assert all(v is not None and v <= 0.25 for v in late.values()), late
    finally:
        p.close()
