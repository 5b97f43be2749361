"""The node's input rule and watch (regtr_ros.inputs), ROS-free: which reliability ``auto`` subscribes with,
and when a matched input's silence or losses call for a warning (logged once, then rate-limited)."""
import pytest

from regtr_ros.inputs import LOSS_WINDOW_S, WARN_EVERY_S, InputHealth, choose_reliability


@pytest.mark.parametrize("offered,expected", [([], None), (["reliable"], "reliable"),
                                              (["reliable", "reliable"], "reliable"),
                                              (["best_effort"], "best_effort"),
                                              (["reliable", "best_effort"], "best_effort")])
def test_auto_is_reliable_only_while_every_publisher_is(offered, expected):
    assert choose_reliability(offered) == expected


def test_no_warning_without_matched_publishers_or_while_clouds_arrive():
    health = InputHealth("/points", silence_s=5.0)
    assert health.update(0.0, 0, [], "none") == "" and health.warning == ""
    assert health.update(100.0, 0, ["best_effort"], "none") == ""  # a publisher on the graph, not matched
    health.update(100.0, 1, ["reliable"], "reliable")
    for k in range(1, 100):
        health.on_message(100.0 + 0.1 * k)
        assert health.update(100.0 + 0.1 * k, 1, ["reliable"], "reliable") == ""
    assert health.received == 99


def test_silence_of_a_matched_publisher_is_logged_once_then_rate_limited():
    health = InputHealth("/points", silence_s=5.0)
    assert health.update(10.0, 1, ["best_effort"], "best_effort") == ""
    assert health.update(14.9, 1, ["best_effort"], "best_effort") == ""
    logged = health.update(15.0, 1, ["best_effort"], "best_effort")
    assert "/points: no cloud from 1 matched publisher (best_effort)" in logged
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" in logged and health.warning == logged
    assert health.update(16.0, 1, ["best_effort"], "best_effort") == "" and health.warning  # still due, not re-logged
    assert health.update(15.0 + WARN_EVERY_S, 1, ["best_effort"], "best_effort")  # reminded
    health.on_message(50.0)  # a cloud ends the episode ...
    assert health.update(50.0, 1, ["best_effort"], "best_effort") == "" and health.warning == ""
    assert "no cloud for 6.0 s" in health.update(56.0, 1, ["best_effort"], "best_effort")  # ... a new one logs again
    values = dict(health.values(56.0))
    assert values["input/points/matched"] == 1 and values["input/points/publisher_reliability"] == "best_effort"
    assert values["input/points/seconds_since_message"] == "6.0" and values["input/points/warning"]


def test_dds_losses_warn_although_some_clouds_arrive():
    health = InputHealth("/points", silence_s=5.0)
    health.update(0.0, 1, ["best_effort"], "best_effort")
    for k in range(10):
        health.on_message(0.1 * k)
        health.on_lost(2, 0.1 * k)
    logged = health.update(1.0, 1, ["best_effort"], "best_effort")
    assert "lost 20 of the last 30 clouds" in logged
    health.on_message(1.0 + LOSS_WINDOW_S)  # the losses age out of the window
    assert health.update(1.1 + LOSS_WINDOW_S, 1, ["best_effort"], "best_effort") == "" and health.lost == 20


def test_the_watch_can_be_switched_off():
    health = InputHealth("/points", silence_s=0.0)
    health.update(0.0, 1, ["best_effort"], "best_effort")
    health.on_lost(50, 1.0)
    assert health.update(1000.0, 1, ["best_effort"], "best_effort") == "" and health.warning == ""


def test_publishers_that_never_match_a_fixed_reliability_warn():
    health = InputHealth("/points", silence_s=5.0)
    assert health.update(0.0, 0, ["best_effort"], "reliable") == ""
    logged = health.update(5.0, 0, ["best_effort"], "reliable")
    assert "1 publisher (best_effort) but none matches the node's reliable subscription" in logged
    assert "qos_reliability" in logged
    assert health.update(6.0, 1, ["best_effort"], "best_effort") == ""  # matched now (and just so)


def test_publishers_of_another_message_type_warn_at_once():
    health = InputHealth("/points", silence_s=5.0)
    logged = health.update(0.0, 0, [], "none", foreign_types=["sensor_msgs/msg/LaserScan"])
    assert "/points: published as sensor_msgs/msg/LaserScan" in logged and "PointCloud2" in logged
    assert health.update(1.0, 0, [], "none") == "" and health.warning == ""  # that publisher left
