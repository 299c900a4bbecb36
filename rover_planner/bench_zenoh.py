"""`rover-planner bench zenoh`: state publish -> subscriber latency over loopback.

Measured in one process with one clock (`time.perf_counter_ns`), two set-ups:
- direct: a ZenohBus (peer, listening on loopback) and a subscriber peer connected to it;
- router: a router session, the ZenohBus and the subscriber both its clients.
In each, every step publishes one `planner/state` through ZenohBus (a realistic state dict,
JSON, the send time inside; the subscriber decodes the JSON as any consumer would) and, right
after it, one raw `session.put` of a payload of the same size on another key (the send time
in its first 8 bytes; no JSON either way): the peer row. Latency = receive callback time -
send time; the ZenohBus figure includes its JSON encoding and the subscriber's decoding.
Steps are paced at 200 Hz (not the companion's 10 Hz, so the run stays short; both are
express publishers, so nothing is batched either way). `--runs` = samples per series
(default 1000).

Two more rows show why the map, path and events use blocking congestion control: a burst of
150 kB puts to a slow subscriber loses samples with zenoh's default (DROP), none with BLOCK.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time

import numpy as np

from rover_planner import benchutil

log = logging.getLogger(__name__)

STEP_S = 0.005  # 200 Hz
SLOW_SUB_S = 0.005  # the burst rows' subscriber: 5 ms per sample (a busy watcher)


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


class _Sink:
    """Collect receive-time minus send-time, in seconds, keyed by sample index."""

    def __init__(self, decode):
        self._decode = decode
        self._lock = threading.Lock()
        self.latency_s: dict[int, float] = {}

    def __call__(self, sample) -> None:
        t_ns = time.perf_counter_ns()
        idx, sent_ns = self._decode(sample.payload.to_bytes())
        with self._lock:
            self.latency_s[idx] = (t_ns - sent_ns) * 1e-9

    def count(self) -> int:
        with self._lock:
            return len(self.latency_s)


def _decode_state(data: bytes) -> tuple[int, int]:
    obj = json.loads(data)
    return obj["bench_idx"], obj["bench_t_ns"]


def _decode_raw(data: bytes) -> tuple[int, int]:
    return int.from_bytes(data[8:16], "big"), int.from_bytes(data[:8], "big")


def _state(i: int) -> dict:
    return {"x_m": 12.345 + i * 1e-3, "y_m": -3.21, "yaw_rad": 0.7854, "lat_deg": -35.3632621,
            "lon_deg": 149.1652371, "mode": "AUTO", "armed": True,
            "goal": {"x_m": 17.0, "y_m": 18.0}, "route_age_s": 0.12, "cycle_s": 0.0081,
            "counters": {"replans": 42, "uploads": 7, "bad_frames": 0, "holds": 1},
            "bench_idx": i, "bench_t_ns": time.perf_counter_ns()}


def _measure(bus, raw_session, sub_session, n: int) -> tuple[_Sink, _Sink, int]:
    """Publish n states and n raw puts, interleaved; returns both sinks and the payload size."""
    from companion import bus_payloads as bp

    bus_sink, raw_sink = _Sink(_decode_state), _Sink(_decode_raw)
    subs = [sub_session.declare_subscriber(bus.key("planner/state"), bus_sink),
            sub_session.declare_subscriber("bench/raw", raw_sink)]
    raw_pub = raw_session.declare_publisher("bench/raw", express=True)
    try:
        size = len(bp.dumps(bp.state_payload(bus.sysid, _state(0), time.time())))
        pad = b"\0" * max(0, size - 16)
        # wait for both subscriptions to reach the publishers (warm-up samples are not counted)
        deadline = time.monotonic() + 10.0
        while (bus_sink.count() == 0 or raw_sink.count() == 0) and time.monotonic() < deadline:
            bus.publish_state(_state(-1))
            raw_pub.put(time.perf_counter_ns().to_bytes(8, "big") + (2**63).to_bytes(8, "big"))
            time.sleep(0.02)
        bus_sink.latency_s.clear()
        raw_sink.latency_s.clear()
        next_t = time.perf_counter()
        for i in range(n):
            bus.publish_state(_state(i))
            raw_pub.put(time.perf_counter_ns().to_bytes(8, "big") + i.to_bytes(8, "big") + pad)
            next_t += STEP_S
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        deadline = time.monotonic() + 2.0
        while (bus_sink.count() < n or raw_sink.count() < n) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        for s in subs:
            s.undeclare()
        raw_pub.undeclare()
    return bus_sink, raw_sink, size


def _row(name: str, label: str, sink: _Sink, n: int, size: int,
         peer_median_s: float | None) -> dict:
    lat = np.array([v for k, v in sink.latency_s.items() if 0 <= k < n], dtype=float)
    row = {"name": name, "label": label, "samples": int(lat.size), "lost": int(n - lat.size),
           "payload_bytes": int(size),
           "median_s": float(np.median(lat)) if lat.size else float("nan"),
           "p95_s": float(np.percentile(lat, 95)) if lat.size else float("nan"),
           "p99_s": float(np.percentile(lat, 99)) if lat.size else float("nan"),
           "max_s": float(lat.max()) if lat.size else float("nan")}
    if peer_median_s is not None:
        row["ratio_to_peer"] = row["median_s"] / peer_median_s if peer_median_s > 0 else None
        row["peer"] = "raw zenoh put/sub, same payload size, same run"
    return row


def _burst_rows(count: int, size_bytes: int = 150_000) -> list[dict]:
    """Why map and events use BLOCK: a burst of `count` map-sized puts to a subscriber that
    takes SLOW_SUB_S per sample, with zenoh's default congestion control (DROP) and BLOCK."""
    import zenoh

    from companion.zenoh_config import open_session

    rows = []
    ep = _free_endpoint()
    pub_s = open_session("peer", (), [ep], timeout_s=10.0)
    sub_s = open_session("peer", [ep], (), timeout_s=10.0)
    try:
        for label, cc in (("DROP (zenoh default)", zenoh.CongestionControl.DROP),
                          ("BLOCK (ZenohBus map, path, events)", zenoh.CongestionControl.BLOCK)):
            lock, got = threading.Lock(), [0]

            def slow(_sample):
                time.sleep(SLOW_SUB_S)
                with lock:
                    got[0] += 1
            sub = sub_s.declare_subscriber("bench/burst", slow)
            pub = pub_s.declare_publisher("bench/burst", congestion_control=cc)
            deadline = time.monotonic() + 10.0
            while got[0] == 0 and time.monotonic() < deadline:   # subscription in place
                pub.put(b"warm-up")
                time.sleep(0.05)
            with lock:
                got[0] = 0
            data = b"\0" * size_bytes
            t0 = time.perf_counter()
            for _ in range(count):
                pub.put(data)
            send_s = time.perf_counter() - t0
            deadline = time.monotonic() + 5.0 + count * 2 * SLOW_SUB_S
            last, still = -1, 0
            while time.monotonic() < deadline and still < 20:   # until 1 s with no arrival
                with lock:
                    now = got[0]
                still = still + 1 if now == last else 0
                last = now
                time.sleep(0.05)
            sub.undeclare()
            pub.undeclare()
            rows.append({"name": f"zenoh burst of {count} x {size_bytes // 1000} kB puts to a "
                                 f"{SLOW_SUB_S * 1000:.0f} ms/sample subscriber, {label}",
                         "label": f"burst, {label.split()[0]}", "samples": int(last),
                         "lost": int(count - last), "payload_bytes": size_bytes,
                         "send_s": send_s})
    finally:
        sub_s.close()
        pub_s.close()
    return rows


def run(args) -> int:
    """Run the suite; prints a table, writes `--json FILE` if asked. Returns 0."""
    from companion.bus import ZenohBus
    from companion.zenoh_config import open_session

    n = int(getattr(args, "runs", None) or 1000)
    rows = []
    # direct: bus (peer, listening) <- subscriber peer; the raw put leaves the bus's session
    ep = _free_endpoint()
    with ZenohBus(1, listen=[ep]) as bus:
        sub = open_session("peer", [ep], timeout_s=10.0)
        try:
            bus_sink, raw_sink, size = _measure(bus, bus.session, sub, n)
        finally:
            sub.close()
    raw_row = _row("zenoh raw put->sub, peer to peer (loopback)", "raw put, peer", raw_sink,
                   n, size, None)
    rows += [_row("zenoh state publish->subscriber via ZenohBus, peer to peer (loopback)",
                  "ZenohBus state, peer", bus_sink, n, size, raw_row["median_s"]), raw_row]
    # through a router: both ends are its clients
    ep = _free_endpoint()
    router = open_session("router", (), [ep], timeout_s=10.0)
    try:
        with ZenohBus(2, mode="client", connect=[ep]) as bus:
            sub = open_session("client", [ep], timeout_s=10.0)
            try:
                bus_sink, raw_sink, size = _measure(bus, bus.session, sub, n)
            finally:
                sub.close()
    finally:
        router.close()
    raw_row = _row("zenoh raw put->sub, clients of one router (loopback)",
                   "raw put, via router", raw_sink, n, size, None)
    rows += [_row("zenoh state publish->subscriber via ZenohBus, clients of one router (loopback)",
                  "ZenohBus state, via router", bus_sink, n, size, raw_row["median_s"]), raw_row]

    rows += _burst_rows(max(50, n // 4))

    benchutil.print_table(
        f"bench zenoh: state latency over loopback, {n} samples per row at 200 Hz",
        ["series", "median", "p95", "p99", "max", "lost", "ratio to raw"],
        [[r["label"], benchutil.fmt_s(r.get("median_s", float("nan"))),
          benchutil.fmt_s(r.get("p95_s", float("nan"))),
          benchutil.fmt_s(r.get("p99_s", float("nan"))),
          benchutil.fmt_s(r.get("max_s", float("nan"))), r["lost"],
          f"{r['ratio_to_peer']:.2f}" if r.get("ratio_to_peer") else "-"] for r in rows])
    for r in rows:
        del r["label"]
    if getattr(args, "json", None):
        benchutil.write_json(args.json, benchutil.bench_object(rows))
    return 0
