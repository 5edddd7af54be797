"""A :class:`~swarmsearch.vehicles.Vehicle` over MAVLink, through MAVSDK's native binding.

MAVSDK (``pip install mavsdk``, version 4 or later: the ctypes binding of the C++
library, no ``mavsdk_server`` process) runs the MAVLink mission protocol -
``MISSION_COUNT``, ``MISSION_REQUEST_INT``, ``MISSION_ITEM_INT``, ``MISSION_ACK`` - with
its own per-message timeouts and retransmissions. On top of that this module bounds
every transfer by ``timeout`` seconds and retries a transfer that timed out or found
the vehicle busy.

For the C2 server it also reports telemetry (:meth:`MavsdkVehicle.watch`: position,
battery, flight mode, landed state, armed state and mission progress, delivered by
MAVSDK's own threads through its synchronous callbacks) and sends commands: arm,
mission start, hold and return to launch.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Sequence
from typing import Any

from swarmsearch.errors import SwarmSearchError
from swarmsearch.vehicles.mission import MissionItem

logger = logging.getLogger("swarmsearch")

#: Transfers retried after a timeout or a busy vehicle, on top of MAVSDK's own.
RETRIES = 2

_log_forwarding = False


def _mavsdk() -> Any:
    try:
        import mavsdk
    except ImportError as err:
        raise SwarmSearchError(
            f"talking to vehicles needs MAVSDK >= 4 ({err}): pip install 'swarmsearch[mavlink]'"
        ) from None
    _forward_logs(mavsdk)
    return mavsdk


def _forward_logs(mavsdk: Any) -> None:
    """Send MAVSDK's log lines to the ``swarmsearch`` logger instead of stdout."""
    global _log_forwarding
    if _log_forwarding:
        return
    levels = {0: logging.DEBUG, 1: logging.DEBUG, 2: logging.WARNING, 3: logging.WARNING}

    def handler(level: Any, message: str, _file: str | None, _line: int) -> bool:
        logger.log(levels.get(int(level), logging.INFO), "mavsdk: %s", message)
        return True

    mavsdk.log_subscribe(handler)
    _log_forwarding = True


class MavsdkVehicle:
    """The first autopilot answering on a MAVSDK connection URL.

    Parameters
    ----------
    url
        MAVSDK connection URL, e.g. ``udpin://0.0.0.0:14540``.
    timeout
        Seconds to wait for the vehicle's heartbeat, and for each transfer.
    """

    def __init__(self, url: str, timeout: float = 10.0) -> None:
        if not (timeout > 0 and math.isfinite(timeout)):
            raise SwarmSearchError(f"timeout: must be a positive number of seconds: {timeout}")
        mavsdk = _mavsdk()
        self.url = url
        self.timeout = timeout
        config = mavsdk.Configuration.create_with_component_type(
            mavsdk.ComponentType.GROUND_STATION
        )
        self._sdk = mavsdk.Mavsdk(config)
        try:
            result = self._sdk.add_any_connection(url)
            if result != mavsdk.ConnectionResult.SUCCESS:
                raise SwarmSearchError(f"cannot open connection {url!r}: {result.name}")
            logger.info("waiting up to %g s for a vehicle on %s", timeout, url)
            self._system = self._sdk.first_autopilot(timeout)
            if self._system is None:
                raise SwarmSearchError(
                    f"no vehicle answered on {url} within {timeout:g} s "
                    "(is it powered, and is the connection URL right?)"
                )
            from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

            self._mission = MissionRaw(self._system)
        except BaseException:
            self.close()
            raise
        self._autopilot = self._system.autopilot_type()
        logger.info("connected to system %d (%s)", self.system_id, self._autopilot.name)

    @property
    def system_id(self) -> int:
        """The vehicle's MAVLink system id."""
        return int(self._system.get_system_id())

    @property
    def is_ardupilot(self) -> bool:
        """Whether the vehicle runs ArduPilot (whose mission item 0 is the home position)."""
        return str(self._autopilot.name) == "ARDUPILOT"

    def upload_mission(self, items: Sequence[MissionItem]) -> None:
        """Upload ``items`` as the vehicle's mission, replacing the one it has.

        Raises
        ------
        SwarmSearchError
            If the vehicle rejects the mission or the transfer does not finish in time.
        """
        from mavsdk.plugins.mission_raw.mission_raw import MissionItem as RawItem
        from mavsdk.plugins.mission_raw.mission_raw import MissionRawResult

        raw = [
            RawItem(
                seq=i,
                frame=it.frame,
                command=it.command,
                current=it.current,
                autocontinue=it.autocontinue,
                param1=it.param1,
                param2=it.param2,
                param3=it.param3,
                param4=it.param4,
                x=it.x,
                y=it.y,
                z=it.alt,
                mission_type=it.mission_type,
            )
            for i, it in enumerate(items)
        ]
        for attempt in range(RETRIES + 1):
            result = self._upload_once(raw)
            if result == MissionRawResult.SUCCESS:
                logger.info("uploaded %d mission items to system %d", len(raw), self.system_id)
                return
            retry = result in (MissionRawResult.TIMEOUT, MissionRawResult.BUSY)
            if not retry or attempt == RETRIES:
                break
            logger.warning(
                "mission upload: %s, retrying (%d/%d)", result.name, attempt + 1, RETRIES
            )
        raise SwarmSearchError(
            f"mission upload to system {self.system_id} on {self.url} failed: {result.name}"
        )

    def _upload_once(self, raw: list[Any]) -> Any:
        from mavsdk.plugins.mission_raw.mission_raw import MissionRawResult

        done = threading.Event()
        outcome: list[Any] = []

        def on_result(result: Any, _user_data: Any) -> None:
            outcome.append(result)
            done.set()

        self._mission.upload_mission_async(raw, on_result)
        if not done.wait(self.timeout):
            try:
                self._mission.cancel_mission_upload()
            except Exception as err:  # the transfer may have ended meanwhile
                logger.debug("cancel_mission_upload: %s", err)
            done.wait(1.0)
            return MissionRawResult.TIMEOUT
        return outcome[0]

    # -- telemetry and commands (used by the C2 server's MAVLink fleet) -----------------------
    def watch(self, callback: Callable[[str, Any], None]) -> None:
        """Report telemetry to ``callback(kind, value)`` as it arrives.

        ``callback`` runs on MAVSDK's threads and must return quickly. Kinds and values:
        ``position`` ``(lat, lon, relative_alt_m)``; ``battery`` remaining fraction 0..1;
        ``flight_mode`` MAVSDK's flight mode name (``MISSION``, ``HOLD``,
        ``RETURN_TO_LAUNCH``, ...); ``landed_state`` (``ON_GROUND``, ``IN_AIR``,
        ``TAKING_OFF``, ``LANDING``, ``UNKNOWN``); ``armed`` bool; ``progress``
        ``(current, total)`` of the mission (``current`` is the item being flown to).
        """
        telemetry = self._telemetry_plugin()
        mission = self._mission

        def guarded(kind: str, convert: Callable[[Any], Any]) -> Callable[[Any, Any], None]:
            def deliver(data: Any, _user_data: Any) -> None:
                try:
                    value = convert(data)
                    if value is not None:
                        callback(kind, value)
                except Exception:  # never let an error escape into MAVSDK's thread
                    logger.exception("telemetry %s from system %d", kind, self.system_id)

            return deliver

        def battery(b: Any) -> float | None:
            percent = float(b.remaining_percent)  # MAVSDK >= 2 reports 0..100
            return None if math.isnan(percent) else min(max(percent / 100.0, 0.0), 1.0)

        telemetry.subscribe_position(
            guarded(
                "position",
                lambda p: (
                    float(p.latitude_deg),
                    float(p.longitude_deg),
                    float(p.relative_altitude_m),
                ),
            )
        )
        telemetry.subscribe_battery(guarded("battery", battery))
        telemetry.subscribe_flight_mode(guarded("flight_mode", lambda m: str(m.name)))
        telemetry.subscribe_landed_state(guarded("landed_state", lambda s: str(s.name)))
        telemetry.subscribe_armed(guarded("armed", bool))
        mission.subscribe_mission_progress(
            guarded("progress", lambda p: (int(p.current), int(p.total)))
        )

    def arm(self) -> None:
        """Arm the vehicle (raises ``SwarmSearchError`` if it refuses or does not answer)."""
        action = self._action_plugin()
        self._command("arm", action.arm_async)

    def set_current_item(self, seq: int) -> None:
        """Make mission item ``seq`` the one flown next (``MISSION_SET_CURRENT``).

        After a new mission is uploaded in flight, autopilots may carry on from the old
        mission's index (ArduPilot does in AUTO), which would skip the new first items.
        """
        self._command(
            "set current mission item",
            lambda on_result: self._mission.set_current_mission_item_async(seq, on_result),
        )

    def start_mission(self) -> None:
        """Start (or resume) the uploaded mission: MAVSDK switches to mission / AUTO mode."""
        self._command("start mission", self._mission.start_mission_async)

    def hold(self) -> None:
        """Stop and hover where it is (hold / loiter mode)."""
        self._command("hold", self._action_plugin().hold_async)

    def return_to_launch(self) -> None:
        """Return to the launch point and land (``MAV_CMD_NAV_RETURN_TO_LAUNCH``)."""
        self._command("return to launch", self._action_plugin().return_to_launch_async)

    def cancel_upload(self) -> None:
        """Cancel a mission upload in progress (nothing happens if there is none)."""
        try:
            self._mission.cancel_mission_upload()
        except Exception as err:  # no transfer, or it ended meanwhile
            logger.debug("cancel_mission_upload: %s", err)

    def _telemetry_plugin(self) -> Any:
        if getattr(self, "_telemetry", None) is None:
            from mavsdk.plugins.telemetry.telemetry import Telemetry

            self._telemetry = Telemetry(self._system)
        return self._telemetry

    def _action_plugin(self) -> Any:
        if getattr(self, "_action", None) is None:
            from mavsdk.plugins.action.action import Action

            self._action = Action(self._system)
        return self._action

    def _command(self, what: str, start: Callable[[Callable[[Any, Any], None]], None]) -> None:
        """Run one MAVSDK ``*_async`` command, bounded by ``timeout``; raise unless SUCCESS."""
        done = threading.Event()
        outcome: list[Any] = []

        def on_result(result: Any, _user_data: Any) -> None:
            outcome.append(result)
            done.set()

        start(on_result)
        if not done.wait(self.timeout):
            raise SwarmSearchError(
                f"{what}: system {self.system_id} on {self.url} did not answer "
                f"within {self.timeout:g} s"
            )
        result = outcome[0]
        if str(getattr(result, "name", result)) != "SUCCESS":
            raise SwarmSearchError(
                f"{what}: system {self.system_id} on {self.url} refused: "
                f"{getattr(result, 'name', result)}"
            )
        logger.info("%s: system %d accepted", what, self.system_id)

    def close(self) -> None:
        """Release the connection (idempotent)."""
        sdk, self._sdk = getattr(self, "_sdk", None), None
        if sdk is not None:
            sdk.destroy()

    def __enter__(self) -> MavsdkVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
