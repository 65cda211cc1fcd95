"""A node's log lines from its sample path, without rclpy's search for the caller.

rclpy's logger (``node.get_logger().warning(...)``) finds the line that called it with
`inspect` for every message, also for one that its throttle then drops: on this project's
2-core machine the first message of a process took 17-43 ms (inspect builds its table of
every module's file), every later one 0.35-2 ms. In a real-time node's callback that is
samples late. `QuickLog` gives rcutils the same message (same format, same ``/rosout``
record, same logger name and caller's function, file and line) with the caller read from
its frame directly: about 6 us a message. A ``throttle_s`` keeps one message per call site
in that many seconds (monotonic clock), as rclpy's ``throttle_duration_sec`` does.

It calls the logging function of rclpy's C extension that the rclpy logger itself ends in
(``rclpy_logging_rcutils_log``), an rclpy internal: `QuickLog` falls back to the rclpy
logger if it is not there.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import LoggingSeverity

_LOG = getattr(_rclpy, 'rclpy_logging_rcutils_log', None)


class QuickLog:
    """The log of a node's logger (``node.get_logger()``) for its sample path."""

    def __init__(self, logger: Any) -> None:
        """logger: an rclpy logger (``RcutilsLogger``)."""
        self.logger = logger
        self.name: str = logger.name
        self._next_s: dict[tuple[object, int], float] = {}  # throttled call site -> next time

    def _log(self, severity: LoggingSeverity, message: str, throttle_s: float) -> None:
        if not self.logger.is_enabled_for(severity):
            return
        caller = sys._getframe(2)
        if throttle_s > 0:
            site = (caller.f_code, caller.f_lineno)
            now = time.monotonic()
            if now < self._next_s.get(site, 0.0):
                return
            self._next_s[site] = now + throttle_s
        if _LOG is None:  # another rclpy: its own logger
            self.logger.log(message, severity)
            return
        code = caller.f_code
        _LOG(severity, self.name, message, code.co_name, code.co_filename, caller.f_lineno)

    def info(self, message: str, throttle_s: float = 0.0) -> None:
        self._log(LoggingSeverity.INFO, message, throttle_s)

    def warning(self, message: str, throttle_s: float = 0.0) -> None:
        self._log(LoggingSeverity.WARN, message, throttle_s)

    def error(self, message: str, throttle_s: float = 0.0) -> None:
        self._log(LoggingSeverity.ERROR, message, throttle_s)
