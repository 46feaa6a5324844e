"""Robots: JSON lines, and ROS through a real rosbridge-speaking WebSocket server."""

import io
import json
import time

import pytest

from rosbridge_server import RosbridgeServer, free_port
from vplnet.live import (GraspPose, JsonlRobot, RobotConnectionError, RosRobot, Twist,
                         open_robot)


def _lines(buf):
    return [json.loads(line) for line in buf.getvalue().splitlines()]


def test_jsonl_lines_and_the_stop_on_exit_after_an_error():
    buf = io.StringIO()
    with pytest.raises(RuntimeError):
        with JsonlRobot(stream=buf) as r:
            r.send(Twist((0.01, -0.02, 0.0)), 0.05)
            r.grasp("cube", GraspPose((0.0, 0.01, 0.0), 15.0, 0.04))
            raise RuntimeError("boom")
    lines = _lines(buf)
    assert [line["type"] for line in lines] == ["twist", "grasp", "stop"]
    assert lines[0]["linear"] == [0.01, -0.02, 0.0] and lines[0]["frame"] == "tool"
    assert lines[0]["dt"] == 0.05 and [line["seq"] for line in lines] == [1, 2, 3]
    assert lines[1]["object"] == "cube" and lines[1]["pose"]["yaw_deg"] == 15.0
    assert lines[2]["linear"] == [0.0, 0.0, 0.0]


def test_a_bad_robot_spec_names_the_parameter():
    for spec in ("serial", "ros:"):
        with pytest.raises(ValueError, match=rf"^spec={spec!r} is not known; expected jsonl, "
                                             "jsonl:PATH, ros:ws://HOST:PORT or sim$"):
            open_robot(spec)


def test_jsonl_file(tmp_path):
    path = tmp_path / "cmds.jsonl"
    with JsonlRobot(path) as r:
        r.send(Twist((0.0, 0.0, 0.02)))
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert [x["type"] for x in lines] == ["twist", "stop"]


def _twists(srv, topic="/vplnet/cmd_vel"):
    return [(c, m["msg"]) for c, m in srv.messages("publish", topic)]


def _lin(msg):
    t = msg["twist"]["linear"]
    return (t["x"], t["y"], t["z"])


def test_ros_publishes_twist_stamped_and_stops_on_exit():
    with RosbridgeServer() as srv:
        with RosRobot(srv.url, topic="/arm/cmd", frame_id="palm_link",
                      status_topic="/arm/status") as r:
            assert r.send(Twist((0.01, 0.0, -0.02)))
            assert srv.wait_for(lambda: len(_twists(srv, "/arm/cmd")) >= 2)
            srv.publish("/arm/status", {"data": "moving"})
            assert srv.wait_for(lambda: r.status == {"data": "moving"})
        assert srv.wait_for(lambda: len(_twists(srv, "/arm/cmd")) >= 3)
        assert srv.advertised["/arm/cmd"] == "geometry_msgs/TwistStamped"
        subs = srv.messages("subscribe")
        assert [m["topic"] for _, m in subs] == ["/arm/status"]
        msgs = [m for _, m in _twists(srv, "/arm/cmd")]
        # a stop on connecting, the command, the stop on exit
        assert [_lin(m) for m in msgs] == [(0, 0, 0), (0.01, 0.0, -0.02), (0, 0, 0)]
        assert all(m["header"]["frame_id"] == "palm_link" for m in msgs)
        assert all(m["twist"]["angular"] == {"x": 0, "y": 0, "z": 0} for m in msgs)
        stamp = msgs[1]["header"]["stamp"]
        assert abs(stamp["secs"] + stamp["nsecs"] / 1e9 - time.time()) < 60


def test_ros_link_drop_stops_drops_commands_and_never_replays():
    with RosbridgeServer() as srv:
        events = []
        with RosRobot(srv.url, reconnect_initial=0.2) as r:
            r.on_connection_change(events.append)
            r.send(Twist((0.01, 0.0, 0.0)))
            assert srv.wait_for(lambda: len(_twists(srv)) >= 2)
            srv.drop(refuse_s=0.6)  # the link goes down and stays down for 0.6 s
            assert srv.wait_for(lambda: not r.connected, 2)
            stale = Twist((0.0, 0.03, 0.0))
            assert r.send(stale) is False and r.dropped == 1
            assert srv.wait_for(lambda: r.connected, 10), "no reconnection"
            assert r.reconnects == 1 and r.disconnects == 1 and events == [False, True]
            assert srv.wait_for(lambda: any(c == 2 for c, _ in _twists(srv)))
            r.send(Twist((-0.01, 0.0, 0.0)))
        assert srv.wait_for(lambda: len([1 for c, _ in _twists(srv) if c == 2]) >= 3)
        first, second = [[_lin(m) for c, m in _twists(srv) if c == k] for k in (1, 2)]
        assert first == [(0, 0, 0), (0.01, 0, 0)]
        # after the reconnect: stand still first, then only the new command, then the exit stop
        assert second == [(0, 0, 0), (-0.01, 0, 0), (0, 0, 0)]
        assert (0.0, 0.03, 0.0) not in first + second
        # the topic was advertised again on the new connection
        assert [c for c, m in srv.messages("advertise", "/vplnet/cmd_vel")] == [1, 2]


def test_ros_unreachable_server_is_a_clear_error():
    port = free_port()
    with pytest.raises(RobotConnectionError, match=f"ws://127.0.0.1:{port} within 0.5 s"):
        RosRobot(f"ws://127.0.0.1:{port}", connect_timeout=0.5).connect()
    with pytest.raises(ValueError, match="ws://HOST:PORT"):
        RosRobot("127.0.0.1:9090")


def test_ros_status_messages_that_are_not_objects_are_one_note(capfd):
    """rosbridge may send anything: a status that is not a JSON object, or a frame that is
    not JSON at all, is ignored with one line each, never a traceback."""
    notes = []
    with RosbridgeServer() as srv:
        with RosRobot(srv.url, log=notes.append) as r:
            assert srv.wait_for(lambda: srv.subscriptions.get("/vplnet/status"))
            srv.publish("/vplnet/status", {"data": "ready"})
            assert srv.wait_for(lambda: r.status == {"data": "ready"})
            for bad in ("hello", [1, 2], None, 3.5):
                srv.publish("/vplnet/status", bad)

            async def garbage():
                for ws in list(srv._clients):
                    for text in ("not json", "[1, 2]", '{"op": "weird"}'):
                        await ws.send(text)

            srv._call(garbage())
            srv.publish("/vplnet/status", {"data": "still here"})
            assert srv.wait_for(lambda: r.status == {"data": "still here"})
            time.sleep(0.2)
    err = capfd.readouterr().err
    assert "Traceback" not in err and err == "", err
    assert sum("not a JSON object" in n for n in notes) == 1, notes
    assert all("\n" not in n for n in notes) and len(notes) <= 5, notes
    assert any(n.startswith("rosbridge: ") for n in notes), notes


def test_ros_bad_status_without_a_log_is_not_a_traceback(caplog):
    """Without ``log`` (the library's default) nothing is rerouted: the status handler
    itself must not raise (roslibpy would log the exception with its traceback)."""
    with RosbridgeServer() as srv:
        with RosRobot(srv.url) as r:
            assert srv.wait_for(lambda: srv.subscriptions.get("/vplnet/status"))
            srv.publish("/vplnet/status", "hello")
            srv.publish("/vplnet/status", {"data": "ok"})
            assert srv.wait_for(lambda: r.status == {"data": "ok"})
    assert not [rec for rec in caplog.records if rec.exc_info], caplog.text


def test_ros_server_that_never_answers_is_one_line_and_nothing_after(capfd):
    """A port that accepts but never speaks WebSocket (autobahn's handshake timeout is 5 s):
    the error is one line, and no stray "dropping connection" line follows it."""
    import socket

    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(5)
        port = silent.getsockname()[1]
        notes = []
        with pytest.raises(RobotConnectionError, match="within 5.5 s"):
            RosRobot(f"ws://127.0.0.1:{port}", connect_timeout=5.5, log=notes.append).connect()
        time.sleep(5.5)  # past a second handshake timeout of the attempt still pending
    err = capfd.readouterr().err
    assert "dropping connection" not in err and "Traceback" not in err and err == "", err
    assert not any("dropping connection" in n for n in notes), notes


def test_the_stop_on_exit_is_published_before_the_connection_closes():
    with RosbridgeServer() as srv:
        r = RosRobot(srv.url)
        with r:
            r.send(Twist((0.01, 0.0, 0.0)))
        # no waiting here: when __exit__ returns, the stop has reached the server
        twists = _twists(srv)
        assert [_lin(m) for _, m in twists][-1] == (0, 0, 0)
        assert [_lin(m) for _, m in twists] == [(0, 0, 0), (0.01, 0, 0), (0, 0, 0)]


# -- hostile rosbridge peers (issue 22, items 3 and 7) ------------------------------------
def _hostile_close_messages():
    return [{"op": "publish", "topic": "close", "msg": {}},
            {"op": "publish", "topic": "ready", "msg": {}},
            {"op": "call_service", "service": "close", "id": "x", "args": {}}]


def test_a_topic_or_service_named_close_does_not_drop_the_link():
    """Item 3: roslibpy emits incoming topics and services on the emitter its own 'close'
    uses; the robot listens to the factory's callbacks instead, so the link stays up,
    later commands and the stop on exit go out, and no "link lost" is announced."""
    changes = []
    with RosbridgeServer() as srv:
        with RosRobot(srv.url, reconnect_initial=0.05) as r:
            r.on_connection_change(changes.append)
            assert r.send(Twist((0.0, 0.02, 0.0)))
            for m in _hostile_close_messages():
                srv.send_raw(json.dumps(m))
            time.sleep(0.3)
            assert r.connected and r.disconnects == 0 and changes == []
            assert r.send(Twist((0.0, 0.01, 0.0)))  # not dropped
            assert r.dropped == 0
        assert srv.wait_for(lambda: len(_twists(srv)) >= 4)
    lins = [_lin(m) for _, m in _twists(srv)]
    # the connection's first stop, the two motions, then the stop on exit, one connection
    assert lins == [(0, 0, 0), (0, 0.02, 0), (0, 0.01, 0), (0, 0, 0)], lins
    assert {c for c, _ in _twists(srv)} == {1} and srv.connections == 1


def test_a_real_link_loss_is_still_seen_and_the_first_message_after_it_is_a_stop():
    changes = []
    with RosbridgeServer() as srv:
        with RosRobot(srv.url, reconnect_initial=0.05) as r:
            r.on_connection_change(changes.append)
            srv.drop()
            assert srv.wait_for(lambda: changes[:2] == [False, True], timeout=10), changes
            assert r.disconnects == 1 and r.reconnects == 1
        assert srv.wait_for(lambda: len(_twists(srv)) >= 3)
    assert [(c, _lin(m)) for c, m in _twists(srv)][:2] == [(1, (0, 0, 0)), (2, (0, 0, 0))]


@pytest.mark.parametrize("kind", ["huge", "compressed bomb"])
def test_a_message_over_the_bound_closes_the_connection_before_it_is_held(kind, monkeypatch):
    """Item 7: autobahn's message and frame payload limits are set (to MAX_ROS_MESSAGE,
    256 KiB here); a bigger message -- incompressible, or deflate-compressed to a few KB --
    closes that connection (1009, counted as the first message past the bound, never
    held whole) and the robot reconnects; the message is never delivered."""
    import os

    from vplnet.live import _robots

    assert _robots.MAX_ROS_MESSAGE >= (256 << 20) * 4 // 3  # a 256 MiB image as base64
    monkeypatch.setattr(_robots, "MAX_ROS_MESSAGE", 256 << 10)
    changes = []
    with RosbridgeServer() as srv:
        with RosRobot(srv.url, reconnect_initial=0.05) as r:
            r.on_connection_change(changes.append)
            body = os.urandom(512 << 10).hex() if kind == "huge" else "0" * (16 << 20)
            text = json.dumps({"op": "publish", "topic": "/vplnet/status",
                               "msg": {"data": body}})
            srv.send_raw(text)
            assert srv.wait_for(lambda: changes[:2] == [False, True], timeout=20), changes
            assert r.status is None and r.disconnects == 1  # never delivered
            assert r.send(Twist((0.0, 0.0, 0.01)))
        # and a message within the bound still is
        assert srv.connections == 2
