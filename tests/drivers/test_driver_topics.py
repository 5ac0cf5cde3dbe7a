"""The hardware drivers serve exactly the sim bridge's topics, with the same types and QoS."""

from __future__ import annotations

import pytest

from hato import rig, topics
from hato_drivers import interfaces


def _rows(names):
    return {(topics.spec(n).name, topics.spec(n).type, topics.spec(n).qos) for n in names}


def test_drivers_publish_exactly_the_rig_state_topics():
    published = interfaces.published_topics()
    assert _rows(published) == {(t.name, t.type, t.qos) for t in topics.RIG_STATE_TOPICS}


def test_drivers_subscribe_exactly_the_rig_command_topics():
    subscribed = interfaces.subscribed_topics()
    assert _rows(subscribed) == {(t.name, t.type, t.qos) for t in topics.RIG_COMMAND_TOPICS}


def test_no_topic_is_served_by_two_drivers():
    seen: dict[str, str] = {}
    for driver, io in interfaces.rig_drivers().items():
        for name in io.publishes:
            assert name not in seen, f"{name} published by {seen.get(name)} and {driver}"
            seen[name] = driver
    assert len(interfaces.rig_drivers()) == 2 * len(rig.SIDES) + len(rig.CAMERAS)


def test_unknown_side_or_camera_is_refused():
    with pytest.raises(ValueError, match="side"):
        interfaces.ur5e_topics("middle")
    with pytest.raises(ValueError, match="camera"):
        interfaces.camera_topics("ceiling")


def test_hw_role_starts_one_node_per_driver_with_a_main():
    import importlib

    from hato import roles

    specs = roles.rig_nodes(roles.RoleOptions(driver="hw"))
    assert {s.name for s in specs} == set(interfaces.rig_drivers())
    for s in specs:
        module = importlib.import_module(s.module)
        assert callable(module.main), s.module
