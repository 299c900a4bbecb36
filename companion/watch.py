"""`rover-planner watch`: rovers seen over Zenoh, live in the terminal or once as JSON.

Finds rovers by their liveliness tokens (`rover/*/alive`) and the companions' queryable
(`get rover/*/planner/state`), then follows `rover/*/planner/{state,path,map,obstacles,events}`.
The live view (rich) shows a table of rovers and, for the selected rover (`--rover`, else
the lowest sysid), its map with the route, obstacles, goal and the rover drawn in, refreshed
in place. `--once --json` prints `{"schema": 1, "rovers": {"<sysid>": <planner/state>}}`
and exits 0, or 1 when no rover answered within `--timeout-s`.

Without `--connect` it connects to `tcp/127.0.0.1:7447` (where `rover-planner router`, or a
companion started with `--zenoh-listen tcp/127.0.0.1:7447`, listens).
"""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import threading
import time

import numpy as np
import zenoh

from companion import bus_payloads as bp
from companion.zenoh_config import DEFAULT_ROUTER_ENDPOINT, open_session

log = logging.getLogger(__name__)


def add_arguments(parser) -> None:
    """Arguments of `rover-planner watch`."""
    parser.add_argument("--connect", "--zenoh-connect", dest="connect", action="append",
                        metavar="EP", default=None,
                        help=f"zenoh endpoint to connect to, repeatable "
                             f"(default {DEFAULT_ROUTER_ENDPOINT})")
    parser.add_argument("--listen", "--zenoh-listen", dest="listen", action="append",
                        metavar="EP", default=None,
                        help="zenoh endpoint to listen on (peer mode; default tcp/127.0.0.1:0)")
    parser.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer",
                        help="join as a peer (default) or as a client of a router")
    parser.add_argument("--rover", type=int, metavar="SYSID", default=None,
                        help="only this rover (default: every rover found)")
    parser.add_argument("--once", action="store_true",
                        help="print the latest state once and exit")
    parser.add_argument("--json", action="store_true", help="with --once: JSON on stdout")
    parser.add_argument("--timeout-s", type=float, default=5.0,
                        help="with --once: how long to look for rovers (default 5 s)")
    parser.add_argument("--refresh-hz", type=float, default=4.0,
                        help="live view refresh rate (default 4)")


# --- discovery ------------------------------------------------------------------------------
def alive_sysids(session: zenoh.Session, timeout_s: float = 1.0) -> set[int]:
    """Sysids whose liveliness token `rover/<sysid>/alive` is declared."""
    out = set()
    for reply in session.liveliness().get("rover/*/alive", timeout=timeout_s):
        if reply.ok is not None:
            sysid = bp.sysid_of_key(str(reply.ok.key_expr))
            if sysid is not None:
                out.add(sysid)
    return out


def query_latest(session: zenoh.Session, selector: str, timeout_s: float = 1.0) -> dict:
    """{(sysid, leaf): payload dict} from the companions' queryables for `selector`.

    Replies that are not valid schema-1 JSON are skipped (logged).
    """
    out = {}
    for reply in session.get(selector, timeout=timeout_s):
        if reply.ok is None:
            continue
        k = str(reply.ok.key_expr)
        sysid = bp.sysid_of_key(k)
        try:
            obj = bp.loads(reply.ok.payload.to_bytes())
        except bp.PayloadError as exc:
            log.warning("reply on %s skipped: %s", k, exc)
            continue
        if sysid is not None:
            out[(sysid, k.split("/", 3)[-1])] = obj
    return out


def find_rover_states(session: zenoh.Session, timeout_s: float, rover: int | None = None,
                      should_stop=None) -> dict[int, dict]:
    """Latest `planner/state` per sysid, looking for up to `timeout_s`.

    Returns as soon as at least one rover answered and every rover with a liveliness token
    answered too; otherwise what was found when the time is up (maybe nothing).
    """
    deadline = time.monotonic() + timeout_s
    selector = "rover/*/planner/state" if rover is None else f"rover/{int(rover)}/planner/state"
    states: dict[int, dict] = {}
    while True:
        step_s = max(0.05, min(1.0, deadline - time.monotonic()))
        alive = alive_sysids(session, step_s)
        if rover is not None:
            alive &= {int(rover)}
        for (sysid, _), obj in query_latest(session, selector, step_s).items():
            states[sysid] = obj
        if states and alive <= set(states):
            return states
        if time.monotonic() >= deadline or (should_stop is not None and should_stop()):
            return states
        time.sleep(0.1)


# --- the live model -------------------------------------------------------------------------
class FleetView:
    """The latest of everything each rover published (fed by zenoh callbacks; thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.rovers: dict[int, dict] = {}
        self.alive: set[int] = set()

    def update(self, sysid: int, leaf: str, obj: dict) -> None:
        """Store payload `obj` of key `rover/<sysid>/<leaf>` (leaf e.g. "planner/state")."""
        with self._lock:
            self.rovers.setdefault(sysid, {})[leaf.removeprefix("planner/")] = obj

    def set_alive(self, sysid: int, alive: bool) -> None:
        """Record a liveliness token appearing or going."""
        with self._lock:
            (self.alive.add if alive else self.alive.discard)(sysid)

    def snapshot(self) -> tuple[dict[int, dict], set[int]]:
        """A shallow copy of (rovers, alive) for rendering."""
        with self._lock:
            return {s: dict(d) for s, d in self.rovers.items()}, set(self.alive)

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh callback for `rover/*/planner/*`."""
        k = str(sample.key_expr)
        sysid = bp.sysid_of_key(k)
        if sysid is None:
            return
        try:
            obj = bp.loads(sample.payload.to_bytes())
        except bp.PayloadError as exc:
            log.debug("sample on %s skipped: %s", k, exc)
            return
        self.update(sysid, k.split("/", 2)[-1], obj)

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        """Zenoh callback for `rover/*/alive` (PUT = appeared, DELETE = gone)."""
        sysid = bp.sysid_of_key(str(sample.key_expr))
        if sysid is not None:
            self.set_alive(sysid, sample.kind == zenoh.SampleKind.PUT)


# --- rendering (pure) -----------------------------------------------------------------------
def render_ascii(data: dict, cols: int = 78, rows: int = 28) -> list[str]:
    """A north-up character map of one rover's latest payloads (pure function).

    `data` holds the rover's decoded "state", "path", "map", "obstacles" (any may be
    missing). Characters: '#' occupied, '.' free, ' ' outside the map, '*' route,
    'o' obstacle, 'G' goal, '@' rover. One character spans s metres east-west and 2·s
    north-south (terminal cells are about twice as tall as wide).
    """
    state, path, gmap = data.get("state") or {}, data.get("path") or {}, data.get("map")
    occ = None
    pts: list[tuple[float, float]] = []
    if gmap is not None:
        try:
            occ, res, (ox, oy) = bp.decode_map(gmap)
        except bp.PayloadError:
            occ = None
    route = [tuple(p) for p in (path.get("points") or []) if p is not None]
    obstacles = [(o.get("x_m"), o.get("y_m")) for o in
                 (data.get("obstacles") or {}).get("obstacles", [])]
    rover = (state.get("x_m"), state.get("y_m"))
    goal = state.get("goal") or {}
    goal_xy = (goal.get("x_m"), goal.get("y_m")) if isinstance(goal, dict) else (None, None)
    pts = [p for p in route + obstacles + [rover, goal_xy]
           if p[0] is not None and p[1] is not None]
    if occ is not None:
        x0, y0 = ox, oy
        x1, y1 = ox + occ.shape[1] * res, oy + occ.shape[0] * res
    elif pts:
        arr = np.asarray(pts, dtype=float)
        x0, y0 = arr.min(axis=0) - 1.0
        x1, y1 = arr.max(axis=0) + 1.0
    else:
        return ["(nothing to draw yet)"]
    span_x, span_y = max(x1 - x0, 1e-6), max(y1 - y0, 1e-6)
    s = max(span_x / cols, span_y / (2 * rows), 1e-6)   # metres per character column
    ncols = max(1, min(cols, math.ceil(span_x / s)))
    nrows = max(1, min(rows, math.ceil(span_y / (2 * s))))
    canvas = np.full((nrows, ncols), " ", dtype="<U1")
    if occ is not None:
        # a character is occupied when any grid cell inside it is
        cx = np.minimum(((np.arange(occ.shape[1]) + 0.5) * res / s).astype(int), ncols - 1)
        cy = np.minimum(((np.arange(occ.shape[0]) + 0.5) * res / (2 * s)).astype(int), nrows - 1)
        blocked = np.zeros((nrows, ncols), dtype=bool)
        rr, cc = np.nonzero(occ)
        blocked[cy[rr], cx[cc]] = True
        canvas[:, :] = "."
        canvas[blocked] = "#"

    def put(x, y, ch):
        c = int((x - x0) / s)
        r = int((y - y0) / (2 * s))
        if 0 <= c < ncols and 0 <= r < nrows:
            canvas[r, c] = ch

    for (xa, ya), (xb, yb) in zip(route, route[1:] or route):
        n = max(1, int(math.hypot(xb - xa, yb - ya) / (0.5 * s)))
        for t in np.linspace(0.0, 1.0, n + 1):
            put(xa + t * (xb - xa), ya + t * (yb - ya), "*")
    for x, y in obstacles:
        if x is not None and y is not None:
            put(x, y, "o")
    if goal_xy[0] is not None and goal_xy[1] is not None:
        put(goal_xy[0], goal_xy[1], "G")
    if rover[0] is not None and rover[1] is not None:
        put(rover[0], rover[1], "@")
    return ["".join(row) for row in canvas[::-1]]   # north up


def _fmt(v, spec: str = ".1f") -> str:
    if v is None:
        return "-"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return format(v, spec)
    return str(v)


def state_line(state: dict) -> str:
    """One line summarising a `planner/state` payload."""
    goal = state.get("goal")
    goal_s = (f"({_fmt(goal.get('x_m'))}, {_fmt(goal.get('y_m'))})"
              if isinstance(goal, dict) else "-")
    cycle = state.get("cycle_s")
    return (f"rover {state.get('sysid')}  {state.get('mode', '-')}  "
            f"{'ARMED' if state.get('armed') else 'disarmed'}  "
            f"pos ({_fmt(state.get('x_m'))}, {_fmt(state.get('y_m'))}) m  goal {goal_s}  "
            f"route age {_fmt(state.get('route_age_s'))} s  "
            f"cycle {_fmt(None if cycle is None else cycle * 1000.0)} ms")


def _renderable(view: FleetView, selected: int | None, now_unix_s: float):
    from rich.console import Group
    from rich.panel import Panel
    from rich.table import Table
    from rich.text import Text

    rovers, alive = view.snapshot()
    table = Table(title="rovers", expand=True)
    for col in ("sysid", "alive", "mode", "armed", "x_m", "y_m", "goal", "route age s",
                "cycle ms", "age s"):
        table.add_column(col)
    for sysid in sorted(set(rovers) | alive):
        st = rovers.get(sysid, {}).get("state") or {}
        goal = st.get("goal")
        cycle = st.get("cycle_s")
        stamp = st.get("time_unix_s")
        table.add_row(str(sysid), "yes" if sysid in alive else "no", str(st.get("mode", "-")),
                      str(st.get("armed", "-")), _fmt(st.get("x_m")), _fmt(st.get("y_m")),
                      f"{_fmt(goal.get('x_m'))}, {_fmt(goal.get('y_m'))}"
                      if isinstance(goal, dict) else "-",
                      _fmt(st.get("route_age_s")),
                      _fmt(None if cycle is None else cycle * 1000.0),
                      _fmt(None if stamp is None else now_unix_s - stamp))
    parts = [table]
    pick = selected if selected is not None else (min(rovers) if rovers else None)
    if pick is not None and pick in rovers:
        data = rovers[pick]
        styles = {"#": "bold white", "*": "green", "o": "red", "G": "bold yellow",
                  "@": "bold cyan", ".": "grey30"}
        text = Text()
        for line in render_ascii(data):
            for ch in line:
                text.append(ch, style=styles.get(ch))
            text.append("\n")
        ev = data.get("events")
        title = state_line(data.get("state") or {"sysid": pick})
        subtitle = (f"last event #{ev.get('seq')}: {ev.get('kind')} "
                    + " ".join(f"{k}={v}" for k, v in ev.items()
                               if k not in ("schema", "sysid", "time_unix_s", "kind", "seq"))
                    if ev else "no events yet")
        parts.append(Panel(text, title=title, subtitle=subtitle[:120]))
    else:
        parts.append(Text("waiting for rovers ..."))
    return Group(*parts)


# --- the command ----------------------------------------------------------------------------
def _run_once(session, args, timeout_s: float) -> int:
    states = find_rover_states(session, timeout_s, args.rover)
    if args.json:
        sys.stdout.write(json.dumps({"schema": bp.SCHEMA,
                                     "rovers": {str(k): v for k, v in sorted(states.items())}})
                         + "\n")
    else:
        for sysid in sorted(states):
            sys.stdout.write(state_line(states[sysid]) + "\n")
        if not states:
            sys.stdout.write("no rover answered\n")
    sys.stdout.flush()
    return 0 if states else 1


def _run_live(session, args, stop: threading.Event) -> int:
    from rich.console import Console
    from rich.live import Live

    view = FleetView()
    sel = "rover/*" if args.rover is None else f"rover/{int(args.rover)}"
    subs = [session.declare_subscriber(f"{sel}/planner/*", view.on_sample),
            session.liveliness().declare_subscriber(f"{sel}/alive", view.on_liveliness,
                                                    history=True)]
    try:
        for (sysid, leaf), obj in query_latest(session, f"{sel}/planner/**").items():
            view.update(sysid, leaf, obj)
        period_s = 1.0 / max(args.refresh_hz, 0.1)
        console = Console()
        if not console.is_terminal:   # piped: one frame per refresh, nothing redrawn in place
            while not stop.wait(period_s):
                console.print(_renderable(view, args.rover, time.time()))
                console.file.flush()
            return 0
        with Live(_renderable(view, args.rover, time.time()), console=console,
                  refresh_per_second=max(args.refresh_hz, 0.1), screen=False) as live:
            while not stop.wait(period_s):
                live.update(_renderable(view, args.rover, time.time()))
    finally:
        for sub in subs:
            sub.undeclare()
    return 0


def run(args) -> int:
    """`rover-planner watch`: live view, or `--once [--json]` (exit 1 if no rover answered)."""
    from rover_planner.cli import CliError

    if args.json and not args.once:
        raise CliError("--json needs --once")
    if not args.timeout_s > 0:
        raise CliError("--timeout-s must be > 0")
    connect = args.connect or [DEFAULT_ROUTER_ENDPOINT]
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        start = time.monotonic()
        try:
            session = open_session(args.zenoh_mode, connect, args.listen,
                                   timeout_s=args.timeout_s if args.once else 3600.0,
                                   should_stop=stop.is_set)
        except ValueError as exc:
            raise CliError(str(exc)) from None
        except zenoh.ZError as exc:
            if args.once:
                log.error("no zenoh router reachable at %s: %s", connect, exc)
                if args.json:
                    sys.stdout.write(json.dumps({"schema": bp.SCHEMA, "rovers": {}}) + "\n")
                return 1
            raise CliError(f"cannot open zenoh session: {exc}") from None
        try:
            if args.once:
                left_s = max(0.1, args.timeout_s - (time.monotonic() - start))
                return _run_once(session, args, left_s)
            return _run_live(session, args, stop)
        finally:
            session.close()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
