"""The mission protocol server as a pure state machine (a fake clock, no sockets)."""

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock.mission import REQUEST_RETRIES, REQUEST_TIMEOUT_S, MISSION, MissionServer, \
    MissionStore, home_item


class FakeLink:
    def __init__(self, up=True):
        self.up = up

    def connected(self):
        return self.up


def msg(cls, *args, src=(255, 190)):
    m = cls(*args)
    m._header = mavlink.MAVLink_header(m.id, srcSystem=src[0], srcComponent=src[1])
    return m


def item(seq, lat=-353632000, lon=1491652000):
    return msg(mavlink.MAVLink_mission_item_int_message, 1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0,
               lat, lon, 0.0, MISSION)


def make():
    sent, accepted, now = [], [], [0.0]
    store = MissionStore(home_item(-353632620, 1491652370, 584.0))
    server = MissionServer(store, lambda link, m: sent.append((link, m)), accepted.append,
                           wall_clock=lambda: now[0])
    return store, server, sent, accepted, now


def test_upload_requests_each_item_of_the_sender_and_acks():
    store, server, sent, accepted, _now = make()
    link = FakeLink()
    server.handle(link, msg(mavlink.MAVLink_mission_count_message, 1, 1, 3, MISSION))
    for seq in range(3):
        _l, req = sent[-1]
        assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == seq
        assert (req.target_system, req.target_component) == (255, 190)
        server.handle(link, item(seq, lon=1491652000 + seq))
    assert sent[-1][1].get_type() == "MISSION_ACK" and sent[-1][1].type == 0
    assert accepted == [MISSION] and store.count() == 3 and server.uploads_completed == 1
    assert store.items()[0].y == 1491652370             # item 0 reads back as home
    assert store.items()[2].y == 1491652002


def test_wrong_sequence_and_strangers_are_not_stored():
    store, server, sent, _acc, _now = make()
    link, other = FakeLink(), FakeLink()
    server.handle(link, msg(mavlink.MAVLink_mission_count_message, 1, 1, 2, MISSION))
    server.handle(link, item(1))                         # out of order: asked again for 0
    assert sent[-1][1].seq == 0 and len(sent) == 2
    stray = item(0)
    stray._header = mavlink.MAVLink_header(stray.id, srcSystem=7, srcComponent=1)
    server.handle(link, stray)                           # not the uploader: ignored
    server.handle(other, item(0))                        # other link: ignored
    assert len(sent) == 2 and store.count() == 1
    refused = msg(mavlink.MAVLink_mission_count_message, 1, 1, 2, MISSION, src=(7, 1))
    server.handle(other, refused)
    assert sent[-1][1].type == mavlink.MAV_MISSION_DENIED


def test_unanswered_requests_are_resent_then_the_upload_is_cancelled():
    _store, server, sent, _acc, now = make()
    link = FakeLink()
    server.handle(link, msg(mavlink.MAVLink_mission_count_message, 1, 1, 2, MISSION))
    server.poll()
    assert len(sent) == 1                                # not yet timed out
    for k in range(REQUEST_RETRIES):
        now[0] += REQUEST_TIMEOUT_S
        server.poll()
        assert sent[-1][1].get_type() == "MISSION_REQUEST_INT" and len(sent) == 2 + k
    now[0] += REQUEST_TIMEOUT_S
    server.poll()
    assert sent[-1][1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert server.upload is None


def test_a_hung_up_uploader_frees_the_protocol_and_count_zero_clears():
    store, server, sent, accepted, _now = make()
    link = FakeLink()
    server.handle(link, msg(mavlink.MAVLink_mission_count_message, 1, 1, 2, MISSION))
    link.up = False
    server.poll()
    assert server.upload is None
    server.handle(link, msg(mavlink.MAVLink_mission_count_message, 1, 1, 0, MISSION))
    assert sent[-1][1].type == 0 and store.count() == 1 and accepted == [MISSION]


def test_download_of_the_stored_mission():
    store, server, sent, _acc, _now = make()
    link = FakeLink()
    server.handle(link, msg(mavlink.MAVLink_mission_request_list_message, 1, 1, MISSION))
    assert sent[-1][1].get_type() == "MISSION_COUNT" and sent[-1][1].count == 1
    server.handle(link, msg(mavlink.MAVLink_mission_request_int_message, 1, 1, 0, MISSION))
    assert sent[-1][1].x == -353632620
    server.handle(link, msg(mavlink.MAVLink_mission_request_int_message, 1, 1, 5, MISSION))
    assert sent[-1][1].type == mavlink.MAV_MISSION_INVALID_SEQUENCE
