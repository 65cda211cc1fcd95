"""QuickLog: a node's sample-path log lines, as rclpy's logger writes them, throttled alike."""

from __future__ import annotations

import pytest
from rclpy.logging import LoggingSeverity, get_logger

from pendubot_msgs_py.quick_log import QuickLog

pytestmark = pytest.mark.unit


def test_a_line_goes_out_under_the_logger_name_with_its_severity(capfd) -> None:
    log = QuickLog(get_logger('quick_log_test'))
    log.warning('no motor_voltage for 0.05 s')
    log.error('the balance law failed')
    err = capfd.readouterr().err
    assert '[WARN]' in err and '[quick_log_test]: no motor_voltage for 0.05 s' in err
    assert '[ERROR]' in err and '[quick_log_test]: the balance law failed' in err


def test_a_throttled_call_site_says_it_once_per_period(capfd) -> None:
    log = QuickLog(get_logger('quick_log_throttle'))
    for k in range(5):
        log.warning(f'dropped {k}', throttle_s=60.0)  # one call site
    log.warning('another site', throttle_s=60.0)
    err = capfd.readouterr().err
    assert 'dropped 0' in err and 'dropped 1' not in err and 'dropped 4' not in err
    assert 'another site' in err


def test_a_severity_below_the_logger_level_writes_nothing(capfd) -> None:
    logger = get_logger('quick_log_level')
    logger.set_level(LoggingSeverity.ERROR)
    QuickLog(logger).warning('not shown')
    QuickLog(logger).info('not shown either')
    assert 'not shown' not in capfd.readouterr().err
