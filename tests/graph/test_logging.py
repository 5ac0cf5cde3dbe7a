"""Node loggers: throttling and ``once`` act per call site, as in rclpy."""

from __future__ import annotations

from hato.graph.logging import Logger


def _warn_left(log: Logger) -> bool:
    return log.warning("left arm command rejected", throttle_duration_sec=60.0)


def _warn_right(log: Logger) -> bool:
    return log.warning("right hand command rejected", throttle_duration_sec=60.0)


def test_throttle_is_per_call_site(capsys):
    log = Logger("t")
    assert _warn_left(log)
    assert _warn_right(log)  # another call site: not silenced by the first
    assert not _warn_left(log)  # the same site within its period: throttled
    assert not _warn_right(log)
    err = capsys.readouterr().err
    assert err.count("left arm command rejected") == 1
    assert err.count("right hand command rejected") == 1


def test_once_and_skip_first_are_per_call_site(capsys):
    log = Logger("t")
    printed = [log.info(f"message {i}", once=True) for i in range(3)]
    assert printed == [True, False, False]  # one site: once, whatever the text
    assert log.info("another site", once=True)
    skipped = [log.info("skipped first", skip_first=True) for _ in range(2)]
    assert skipped == [False, True]
    assert "skipped first" in capsys.readouterr().err
