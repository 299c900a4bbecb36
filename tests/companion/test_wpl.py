"""QGC WPL 110: written, parsed back to the same items, malformed files named by line."""

import pytest

from companion.wpl import (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, WplFormatError,
                           format_wpl, parse_wpl, route_items)


def test_round_trip_keeps_every_item():
    items = route_items((-35.363262, 149.165237, 584.0),
                        [(-35.36320001, 149.16520002), (-35.3631, 149.1651)])
    text = format_wpl(items)
    assert text.splitlines()[0] == "QGC WPL 110"
    back = parse_wpl(text)
    assert back == items
    assert back[0].frame == MAV_FRAME_GLOBAL and back[0].current == 1 and back[0].alt_m == 584.0
    assert all(it.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT for it in back[1:])


def test_mavproxy_style_fields_are_tab_separated_twelve():
    line = format_wpl(route_items((1.0, 2.0), [(1.5, 2.5)])).splitlines()[2]
    fields = line.split("\t")
    assert len(fields) == 12
    assert fields[:4] == ["1", "0", "3", "16"] and fields[8:10] == ["1.5", "2.5"]


@pytest.mark.parametrize("text, where", [
    ("hello\n", ":1:"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", ":2:"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t3\t1\n", ":2:"),
    ("QGC WPL 110\n1\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", ":2:"),
])
def test_malformed_files_name_the_line(text, where):
    with pytest.raises(WplFormatError, match=f"mission.txt{where}"):
        parse_wpl(text, "mission.txt")
