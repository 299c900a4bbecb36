"""The companion's Zenoh debug and fleet bus: one session, the planner's keys, goal input.

Keys and payloads are documented in `companion.bus_payloads`. Use it as a context manager,
and close it on SIGTERM (turn the signal into a normal return or an exception in the main
thread): a zenoh session left open with a callback subscriber hangs the interpreter at exit,
and closing it from `atexit` is too late (measured with eclipse-zenoh 1.10.2).

    with ZenohBus(sysid=1) as bus:
        bus.on_goal(lambda goal: ...)          # runs on a zenoh thread
        bus.publish_state({"x_m": 1.0, ...})

Callbacks (`on_goal`, `on_peer_obstacles`) run on zenoh's threads: hand their data to the
companion's loop through a queue or a lock. Publishing is thread-safe.

Congestion control: state and obstacles use zenoh's default (drop under load: the next one
supersedes it); path, map and events use BLOCK, since zenoh's default drops them under load.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable, Iterable

import zenoh

from companion import bus_payloads as bp
from companion.zenoh_config import open_session

log = logging.getLogger(__name__)


class ZenohBus:
    """One zenoh session publishing a rover's planner state, and taking its goals.

    `sysid`: the vehicle's MAVLink system id (the `<sysid>` of the keys). `mode`, `connect`,
    `listen`: see `companion.zenoh_config` (defaults: peer, loopback only, multicast off;
    `listen=None` = the mode's default). `home_latlon`: (lat_deg, lon_deg[, alt_m]) of the
    ENU origin, needed for lat/lon payloads (can be set later with `set_home`).
    `open_timeout_s`: how long a client keeps retrying to reach its router.
    `min_map_interval_s`: maps published closer together than this are skipped.
    """

    def __init__(self, sysid: int, mode: str = "peer", connect: Iterable[str] = (),
                 listen: Iterable[str] | None = None, home_latlon=None, *,
                 open_timeout_s: float = 30.0, min_map_interval_s: float = 1.0,
                 clock: Callable[[], float] = time.time) -> None:
        self.sysid = int(sysid)
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid must be 1..255, got {sysid}")
        self._clock = clock
        self._lock = threading.Lock()
        self._home = None if home_latlon is None else tuple(float(v) for v in home_latlon)
        self._latest: dict[str, bytes] = {}
        self._event_seq = 0
        self._min_map_interval_s = float(min_map_interval_s)
        self._last_map_mono = -float("inf")
        self._goal_callbacks: list[Callable[[bp.Goal], None]] = []
        self._obstacle_callbacks: list[Callable[[dict], None]] = []
        self._goal_sub = None
        self._obstacle_sub = None
        self._closed = False
        #: counters: goals accepted / rejected, peer obstacle payloads accepted / rejected
        self.stats = {"goals_ok": 0, "goals_rejected": 0, "peer_obstacles_ok": 0,
                      "peer_obstacles_rejected": 0, "maps_skipped": 0}
        self._session = open_session(mode, connect, listen, timeout_s=open_timeout_s)
        try:
            enc = zenoh.Encoding.APPLICATION_JSON
            block, drop = zenoh.CongestionControl.BLOCK, zenoh.CongestionControl.DROP
            self._pubs = {
                "state": self._session.declare_publisher(
                    self.key("planner/state"), encoding=enc, congestion_control=drop,
                    express=True),
                "path": self._session.declare_publisher(
                    self.key("planner/path"), encoding=enc, congestion_control=block),
                "map": self._session.declare_publisher(
                    self.key("planner/map"), encoding=enc, congestion_control=block,
                    priority=zenoh.Priority.DATA_LOW),
                "events": self._session.declare_publisher(
                    self.key("planner/events"), encoding=enc, congestion_control=block,
                    express=True, priority=zenoh.Priority.DATA_HIGH),
                "obstacles": self._session.declare_publisher(
                    self.key("planner/obstacles"), encoding=enc, congestion_control=drop),
            }
            self._queryable = self._session.declare_queryable(
                self.key("planner/**"), self._answer_query)
            self._token = self._session.liveliness().declare_token(self.key("alive"))
        except BaseException:
            self._session.close()
            raise
        log.info("zenoh bus open: sysid %d, mode %s, zid %s", self.sysid, mode,
                 self._session.zid())

    # --- lifecycle -------------------------------------------------------------------------
    def __enter__(self) -> "ZenohBus":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for ent in [self._token, self._queryable, self._goal_sub, self._obstacle_sub,
                    *self._pubs.values()]:
            if ent is None:
                continue
            try:
                ent.undeclare()
            except zenoh.ZError as exc:
                log.debug("undeclare on close: %s", exc)
        self._session.close()
        log.info("zenoh bus closed: sysid %d", self.sysid)

    @property
    def closed(self) -> bool:
        """True once `close` has run."""
        return self._closed

    @property
    def session(self) -> zenoh.Session:
        """The underlying zenoh session (for extra declarations; do not close it)."""
        return self._session

    def key(self, leaf: str) -> str:
        """This rover's key `rover/<sysid>/<leaf>`."""
        return bp.key(self.sysid, leaf)

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> None:
        """Set the ENU origin used for lat/lon in path, obstacles and goals."""
        self._home = (float(lat_deg), float(lon_deg), float(alt_m))

    @property
    def home_latlon(self):
        """(lat_deg, lon_deg, alt_m) of the ENU origin, or None while unknown."""
        return self._home

    # --- publishing ------------------------------------------------------------------------
    def _put(self, leaf: str, obj: dict) -> bytes:
        data = bp.dumps(obj)
        with self._lock:
            if self._closed:
                return data
            self._latest[leaf] = data
        try:
            self._pubs[leaf].put(data)
        except zenoh.ZError:
            if not self._closed:   # a put racing close() is dropped quietly
                raise
        return data

    def publish_state(self, state: dict) -> None:
        """Publish `planner/state` (fields: see `bus_payloads.state_payload`); caller at 10 Hz."""
        self._put("state", bp.state_payload(self.sysid, state, self._clock()))

    def publish_path(self, path: dict) -> None:
        """Publish `planner/path` ({"points": [[x_m, y_m]...], "global", "local"}, ENU m).

        `points_latlon` is added from home when known; call on change and at 1 Hz.
        """
        self._put("path", bp.path_payload(self.sysid, path, self._clock(), self._home))

    def publish_map(self, grid, stamp_s: float) -> bool:
        """Publish `planner/map` (GridMap or 2-D bool array; encoding in `bp.map_payload`).

        Returns False (and publishes nothing) when the last map went out less than
        `min_map_interval_s` ago, so the caller may call it every cycle.
        """
        now = time.monotonic()
        if now - self._last_map_mono < self._min_map_interval_s:
            self.stats["maps_skipped"] += 1
            return False
        self._last_map_mono = now
        self._put("map", bp.map_payload(self.sysid, grid, stamp_s, self._clock()))
        return True

    def publish_event(self, kind: str, **fields) -> None:
        """Publish one `planner/events` record (kind, seq, and the given JSON-able fields)."""
        with self._lock:
            self._event_seq += 1
            seq = self._event_seq
        self._put("events", bp.event_payload(self.sysid, kind, seq, self._clock(), **fields))

    def publish_obstacles(self, obstacles: dict) -> bool:
        """Publish `planner/obstacles` from {"obstacles": [{"x_m","y_m","radius_m","seen_unix_s"}]}.

        Positions go out as lat/lon as well, so needs home: returns False (nothing sent)
        while home is unknown.
        """
        if self._home is None:
            log.debug("obstacles not published: home unknown")
            return False
        self._put("obstacles", bp.obstacles_payload(
            self.sysid, obstacles.get("obstacles", ()), self._clock(), self._home))
        return True

    # --- input -----------------------------------------------------------------------------
    def on_goal(self, callback: Callable[[bp.Goal], None]) -> None:
        """Call `callback(goal: bus_payloads.Goal)` (ENU m) for each valid `rover/<sysid>/goal`.

        A bad payload is not passed on: a `goal_rejected` event names why. Valid ones are
        announced with a `goal_received` event.
        """
        self._goal_callbacks.append(callback)
        if self._goal_sub is None:
            self._goal_sub = self._session.declare_subscriber(self.key("goal"), self._goal_sample)

    def _goal_sample(self, sample: zenoh.Sample) -> None:
        raw = sample.payload.to_bytes()
        try:
            goal = bp.parse_goal(raw, self._home)
        except bp.PayloadError as exc:
            self.stats["goals_rejected"] += 1
            log.warning("goal rejected: %s", exc)
            self.publish_event("goal_rejected", reason=str(exc),
                               payload=raw[:200].decode("utf-8", "replace"))
            return
        self.stats["goals_ok"] += 1
        self.publish_event("goal_received", x_m=goal.x_m, y_m=goal.y_m,
                           lat_deg=goal.lat_deg, lon_deg=goal.lon_deg)
        for cb in list(self._goal_callbacks):
            try:
                cb(goal)
            except Exception:
                log.exception("goal callback failed")

    def on_peer_obstacles(self, callback: Callable[[dict], None]) -> None:
        """Call `callback(payload)` for each valid `rover/*/planner/obstacles` of OTHER sysids.

        The payload is as `bus_payloads.obstacles_payload` built it (feed it to
        `companion.shared_obstacles.SharedObstacles.ingest`); bad payloads are logged and
        counted, never passed on.
        """
        self._obstacle_callbacks.append(callback)
        if self._obstacle_sub is None:
            self._obstacle_sub = self._session.declare_subscriber(
                "rover/*/planner/obstacles", self._obstacle_sample)

    def _obstacle_sample(self, sample: zenoh.Sample) -> None:
        key_sysid = bp.sysid_of_key(str(sample.key_expr))
        if key_sysid == self.sysid:
            return
        try:
            obj = bp.parse_obstacles(sample.payload.to_bytes())
            if obj["sysid"] != key_sysid:
                raise bp.PayloadError(f"sysid {obj['sysid']} does not match key {sample.key_expr}")
        except bp.PayloadError as exc:
            self.stats["peer_obstacles_rejected"] += 1
            log.warning("peer obstacles on %s rejected: %s", sample.key_expr, exc)
            return
        self.stats["peer_obstacles_ok"] += 1
        for cb in list(self._obstacle_callbacks):
            try:
                cb(obj)
            except Exception:
                log.exception("peer obstacles callback failed")

    # --- queryable -------------------------------------------------------------------------
    def _answer_query(self, query: zenoh.Query) -> None:
        with self._lock:
            latest = list(self._latest.items())
        asked = query.key_expr
        for leaf, data in latest:
            k = zenoh.KeyExpr(self.key(f"planner/{leaf}"))
            if k.intersects(asked):
                try:
                    query.reply(k, data, encoding=zenoh.Encoding.APPLICATION_JSON)
                except zenoh.ZError as exc:
                    log.debug("query reply failed: %s", exc)


def add_zenoh_arguments(parser) -> None:
    """Add `--zenoh-mode`, `--zenoh-connect EP`..., `--zenoh-listen EP`..., `--no-zenoh`."""
    parser.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                        help="peer (default) or client of a router (fleet)")
    parser.add_argument("--zenoh-connect", action="append", metavar="EP", default=None,
                        help="zenoh endpoint to connect to, repeatable (e.g. tcp/127.0.0.1:7447)")
    parser.add_argument("--zenoh-listen", action="append", metavar="EP", default=None,
                        help="zenoh endpoint to listen on, repeatable "
                             "(peer default tcp/127.0.0.1:0: loopback only)")
    parser.add_argument("--no-zenoh", action="store_true", help="do not open the zenoh bus")


def bus_from_args(args, sysid: int, home_latlon=None, **kwargs) -> ZenohBus | None:
    """A ZenohBus from `add_zenoh_arguments`' flags, or None with `--no-zenoh`.

    Missing attributes take the defaults, so any argparse namespace works.
    """
    if getattr(args, "no_zenoh", False):
        return None
    return ZenohBus(sysid, mode=getattr(args, "zenoh_mode", "peer") or "peer",
                    connect=getattr(args, "zenoh_connect", None) or (),
                    listen=getattr(args, "zenoh_listen", None), home_latlon=home_latlon,
                    **kwargs)
