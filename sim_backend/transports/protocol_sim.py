"""pyserial URL handler for ``sim://``: the virtual device in-process, as a serial port.

``serial.serial_for_url("sim://?mu=0.3&lockstep=1")`` returns a :class:`Serial` (a
:class:`serial.SerialBase`) in front of a fresh :class:`~sim_backend.transports.link.SimLink`, so
any code written for a real port runs unchanged against the simulated rig. Query options are those
of :mod:`sim_backend.transports.options`.

Two clocks:

* **real time** (default): link time follows the wall clock times ``speed``. There is no
  background thread: whichever host thread calls ``read``/``write``/``in_waiting`` first runs the
  ticks that are due, and a blocked ``read`` sleeps on a condition until the next batch of ticks
  (every 2 ms) or until an answer in flight has arrived. So a port nobody touches costs nothing,
  and closing leaks nothing. A device that cannot keep up lets its time slip (it stays
  answerable, see :class:`~sim_backend.transports.link.RealTimeDriver`); the port's
  ``device_clock`` is the device's time, on which the host measures its timeouts.
* **lockstep** (``lockstep=1``): link time advances only inside ``read``, by exactly as much as
  needed for the bytes asked for or by ``timeout`` seconds *of device time*. A test's outcome then
  depends on nothing but its inputs, and runs as fast as the machine allows.

The port's own ``baudrate`` setting is ignored: the line runs at the URL's ``baud`` (the rate the
virtual firmware was built for), as a board would not follow the host's setting either.
"""

from __future__ import annotations

import threading
from typing import Any

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from eccbridge.errors import UsageError
from sim_backend.transports.link import LinkDisconnected, RealTimeDriver, SimLink
from sim_backend.transports.options import SimOptions, parse_url

BATCH_S = 0.002
"""Real time: the longest a blocked read sleeps before running the ticks that fell due."""


class SimUrlError(SerialException, UsageError):
    """A bad ``sim://`` URL: a :class:`serial.SerialException` for pyserial code, and a
    :class:`~eccbridge.errors.UsageError` (exit code 2) for the eccbridge CLI."""


class _LinkClock:
    """A simulated link's time, as a port's ``device_clock``: lockstep link time, or in real time
    the device's present (the wall clock's link time, never beyond where the device is)."""

    def __init__(self, link: SimLink, driver: RealTimeDriver | None) -> None:
        self._link = link
        self._driver = driver

    @property
    def lockstep(self) -> bool:
        """Whether device time passes only while the host reads."""
        return self._driver is None

    def now_s(self) -> float:
        """Device time in seconds."""
        if self._driver is None:
            return self._link.now_s
        return self._driver.device_now_s()


class Serial(SerialBase):
    """A serial port whose other end is the virtual device."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._link: SimLink | None = None
        self._driver: RealTimeDriver | None = None
        self._cond = threading.Condition()
        self.options: SimOptions | None = None
        self._last_dtr = True
        super().__init__(*args, **kwargs)

    # ------------------------------------------------------------------ open / close

    def open(self) -> None:
        """Build the simulated rig from the URL; it boots now (after ``reset_delay_s``)."""
        url = self.port
        if url is None:
            raise SerialException("Port must be configured before it can be used.")
        if self.is_open:
            raise SerialException("Port is already open.")
        try:
            opts = parse_url(url)
        except UsageError as exc:
            raise SimUrlError(str(exc)) from None
        self.options = opts
        with self._cond:
            self._link = opts.build_link(measure_loop=not opts.lockstep)
            if not opts.lockstep:
                self._driver = RealTimeDriver(self._link, opts.speed)
                self._driver.start()
        self.is_open = True

    def close(self) -> None:
        """Close the port; a thread blocked in :meth:`read` returns."""
        with self._cond:
            self.is_open = False
            self._link = None
            self._driver = None
            self._cond.notify_all()

    def _reconfigure_port(self, force_update: bool = False) -> None:
        """Nothing to configure: the line runs at the URL's baud."""

    @property
    def link(self) -> SimLink:
        """The simulated line and device (for tests and tools that look behind the port)."""
        if self._link is None:
            raise PortNotOpenError()
        return self._link

    @property
    def device_clock(self) -> _LinkClock | None:
        """The device's clock (the host's ``DeviceClock`` protocol), None while the port is shut.

        In lockstep it is the only clock that means anything to the device: the host measures its
        timeouts on it and keeps reading while it waits. In real time it is the device's time,
        which runs ``speed`` times the wall clock, or slower when the device cannot keep up.
        """
        if self._link is None:
            return None
        return _LinkClock(self._link, self._driver)

    # ------------------------------------------------------------------ time

    def _catch_up(self) -> SimLink:
        """Run the ticks that are due (real time); raise as a pulled cable would."""
        link = self._link
        if link is None or not self.is_open:
            raise PortNotOpenError()
        if self._driver is not None:
            self._driver.run()
        if link.disconnected:
            raise SerialException(
                f"sim: device disconnected (disconnect_after_s={link.faults.disconnect_after_s:g})"
            )
        return link

    # ------------------------------------------------------------------ I/O

    @property
    def in_waiting(self) -> int:
        """Bytes that have arrived from the device by now."""
        with self._cond:
            link = self._catch_up()
            if self._driver is None:
                return link.host_available()
            return link.to_host.ready(self._driver.link_time(self._driver.clock()))

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes, waiting at most ``timeout`` (device seconds in lockstep)."""
        if size <= 0:
            return b""
        timeout = self.timeout
        with self._cond:
            link = self._catch_up()
            try:
                if self._driver is None:
                    if timeout == 0:
                        return link.host_read(size)
                    return link.lockstep_read(size, timeout)
                return self._read_real_time(link, size, timeout)
            except LinkDisconnected as exc:
                raise SerialException(f"sim: {exc}") from None

    def _read_real_time(self, link: SimLink, size: int, timeout: float | None) -> bytes:
        driver = self._driver
        assert driver is not None
        deadline = None if timeout is None else driver.clock() + timeout
        out = bytearray(self._take(link, driver, size))
        while len(out) < size and timeout != 0:
            now = driver.clock()
            if deadline is not None and now >= deadline:
                break
            wake = driver.next_wake(BATCH_S)
            if deadline is not None:
                wake = min(wake, deadline)
            self._cond.wait(max(0.0, wake - now))
            if not self.is_open or self._link is not link:
                break
            self._catch_up()
            out += self._take(link, driver, size - len(out))
        return bytes(out)

    @staticmethod
    def _take(link: SimLink, driver: RealTimeDriver, size: int) -> bytes:
        """What has reached the host by the wall clock's link time (ticks may run ahead)."""
        return link.host_take(driver.link_time(driver.clock()), size)

    def write(self, b: Any, /) -> int:
        """Send bytes; they reach the device at the line's pace (never blocks)."""
        data = bytes(memoryview(b))
        with self._cond:
            link = self._catch_up()
            try:
                driver = self._driver
                link.host_write(data, None if driver is None else driver.input_s(driver.clock()))
            except LinkDisconnected as exc:
                raise SerialException(f"sim: {exc}") from None
            self._cond.notify_all()
        return len(data)

    def flush(self) -> None:
        """Nothing to wait for: written bytes are on the simulated wire already."""

    def reset_input_buffer(self) -> None:
        """Discard what has arrived and not been read."""
        with self._cond:
            link = self._catch_up()
            if self._driver is None:
                link.host_read()
            else:
                self._take(link, self._driver, 1 << 30)

    def reset_output_buffer(self) -> None:
        """Nothing is buffered on the host side."""

    def cancel_read(self) -> None:
        """Wake a blocked reader (it returns what it has)."""
        with self._cond:
            self._cond.notify_all()

    @property
    def out_waiting(self) -> int:
        """Bytes written and not yet delivered to the device."""
        with self._cond:
            return self._catch_up().to_device.pending

    # ------------------------------------------------------------------ modem lines

    def _update_dtr_state(self) -> None:
        """Asserting DTR resets the board, as the Arduino's auto-reset capacitor does."""
        if not self.is_open or self._link is None:
            return
        dtr = self.dtr
        if dtr and not self._last_dtr:
            with self._cond:
                self._catch_up().reset()
        self._last_dtr = dtr

    def _update_rts_state(self) -> None:
        """RTS is not wired."""

    def _update_break_state(self) -> None:
        """A break is ignored."""

    @property
    def cts(self) -> bool:
        """Not wired: always clear to send."""
        return True

    @property
    def dsr(self) -> bool:
        """Not wired: always ready."""
        return True

    @property
    def ri(self) -> bool:
        """Not wired."""
        return False

    @property
    def cd(self) -> bool:
        """Not wired: always carrier."""
        return True
