"""A :class:`~swarmsearch.vehicles.Vehicle` over MAVLink, through MAVSDK's native binding.

MAVSDK (``pip install mavsdk``, version 4 or later: the ctypes binding of the C++
library, no ``mavsdk_server`` process) runs the MAVLink mission protocol -
``MISSION_COUNT``, ``MISSION_REQUEST_INT``, ``MISSION_ITEM_INT``, ``MISSION_ACK`` - with
its own per-message timeouts and retransmissions. On top of that this module bounds
every transfer by ``timeout`` seconds and retries a transfer that failed in a way a
vehicle that just booted answers (timeout, busy, ``TOO_MANY_MISSION_ITEMS`` - ArduPilot
in its first second - or a protocol error) until ``timeout`` seconds have passed.

For the C2 server it is an :class:`~swarmsearch.vehicles.protocol.Autopilot`: it asks
for telemetry (:meth:`MavsdkVehicle.request_telemetry`: ArduPilot streams nothing until
asked), reports it (:meth:`MavsdkVehicle.watch`, from MAVSDK's own threads) and sends
commands: arm, disarm, set the current mission item, mission start, hold and return to
launch.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from swarmsearch.errors import SwarmSearchError
from swarmsearch.vehicles.mission import MissionItem

logger = logging.getLogger("swarmsearch")

#: Transfers retried after a timeout or a busy vehicle, on top of MAVSDK's own.
RETRIES = 2
#: Upload results worth another try (a vehicle that just booted, a lost packet).
TRANSIENT = ("TIMEOUT", "BUSY", "TOO_MANY_MISSION_ITEMS", "PROTOCOL_ERROR")
#: Seconds between two attempts of an upload that failed transiently.
RETRY_DELAY = 0.5
#: MAVLink messages whose rates are asked for (besides the heartbeat, always sent).
STREAMS = {
    "GLOBAL_POSITION_INT": 33,
    "SYS_STATUS": 1,  # battery (ArduPilot), pre-arm check state
    "GPS_RAW_INT": 24,  # fix type
    "MISSION_CURRENT": 42,
    "BATTERY_STATUS": 147,
    "EXTENDED_SYS_STATE": 245,  # landed state
    "HOME_POSITION": 242,
    "VFR_HUD": 74,  # airspeed, heading
    "WIND": 168,  # ArduPilot's own wind estimate (ardupilotmega dialect)
    "WIND_COV": 231,  # PX4's
}
#: ArduPilot's ``REQUEST_DATA_STREAM`` groups holding them (older firmware ignores
#: ``MAV_CMD_SET_MESSAGE_INTERVAL`` for some): EXTENDED_STATUS, POSITION, EXTRA2
#: (``VFR_HUD``), EXTRA3 (``WIND``).
ARDUPILOT_STREAMS = (2, 6, 11, 12)
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000
#: EXTENDED_SYS_STATE landed states, by value.
LANDED_STATES = ("UNKNOWN", "ON_GROUND", "IN_AIR", "TAKING_OFF", "LANDING")
#: ``GLOBAL_POSITION_INT.hdg`` when the vehicle does not know its heading.
HEADING_UNKNOWN = 65535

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


def _number(fields: dict[str, Any], key: str) -> float:
    """A float field of a message's JSON (NaN when the vehicle sent NaN or null)."""
    value = fields.get(key)
    return math.nan if value is None else float(value)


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
        self._cancelled = threading.Event()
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
        self._cancelled.clear()
        began = time.monotonic()
        attempts = 0
        while True:
            attempts += 1
            result = self._upload_once(raw)
            if result == MissionRawResult.SUCCESS:
                logger.info("uploaded %d mission items to system %d", len(raw), self.system_id)
                return
            late = time.monotonic() - began >= self.timeout
            if result.name not in TRANSIENT or self._cancelled.is_set():
                break
            if late and attempts > RETRIES:
                break
            logger.warning(
                "mission upload to system %d: %s, retrying (attempt %d)",
                self.system_id,
                result.name,
                attempts + 1,
            )
            if self._cancelled.wait(RETRY_DELAY):
                break
        hint = ""
        if result.name == "TOO_MANY_MISSION_ITEMS":
            hint = (
                f" for {len(raw)} items (ArduPilot answers this in its first seconds after "
                "boot; lasting, the vehicle cannot store this many)"
            )
        raise SwarmSearchError(
            f"mission upload to system {self.system_id} on {self.url} failed: "
            f"{result.name}{hint} ({attempts} attempt(s) in {time.monotonic() - began:.1f} s)"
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

        ``callback`` runs on MAVSDK's threads and must return quickly. Nothing is made
        up: a kind is delivered only when the vehicle sent it. Kinds and values:

        * ``position`` ``(lat, lon, relative_alt_m)`` (``GLOBAL_POSITION_INT``; a zero
          position, what ArduPilot sends before it has one, is not delivered);
        * ``battery`` remaining fraction 0..1 (not delivered when the vehicle does not
          estimate it);
        * ``flight_mode`` MAVSDK's flight mode name (``MISSION``, ``HOLD``,
          ``RETURN_TO_LAUNCH``, ...) and ``armed`` bool, with every heartbeat;
        * ``landed_state`` (``ON_GROUND``, ``IN_AIR``, ``TAKING_OFF``, ``LANDING``,
          ``UNKNOWN``; ``EXTENDED_SYS_STATE``);
        * ``current`` ``(seq, total)`` of ``MISSION_CURRENT`` (``total`` 0: not sent)
          and ``reached`` ``seq`` of ``MISSION_ITEM_REACHED``, as the vehicle sent them;
        * ``status_text`` ``(severity, text)`` (``STATUSTEXT``: the autopilot's reasons);
        * ``gps_fix`` the ``GPS_RAW_INT`` fix type (3: 3D fix);
        * ``prearm`` whether the pre-arm checks pass (``SYS_STATUS``, if the vehicle
          reports them: ArduPilot does);
        * ``velocity`` ``(north, east)`` ground velocity in m/s (``GLOBAL_POSITION_INT``
          ``vx``, ``vy``; not delivered with a zero position, i.e. before a fix);
        * ``heading`` degrees true, 0..360 (``GLOBAL_POSITION_INT.hdg`` unless unknown,
          and ``VFR_HUD.heading``);
        * ``airspeed`` m/s (``VFR_HUD``);
        * ``vehicle_type`` the heartbeat's ``MAV_TYPE`` (1 fixed wing, 2 quadrotor, ...);
        * ``wind`` ``(north, east)`` m/s the air moves towards: the autopilot's own
          estimate (ArduPilot ``WIND``, given as the direction it blows from, unless
          exactly calm: ArduPilot not estimating; and ``WIND_COV``, PX4's, unless its
          components are NaN: unknown).

        Values are converted, not judged: the fleet checks that they are finite and
        within bounds (:mod:`swarmsearch.c2.mavlink_fleet`).
        """
        telemetry = self._telemetry_plugin()
        direct = self._direct_plugin()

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

        def position(p: Any) -> tuple[float, float, float] | None:
            lat, lon = float(p.latitude_deg), float(p.longitude_deg)
            if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0.0 and lon == 0.0):
                return None  # no position yet (ArduPilot sends zeros until it has one)
            return lat, lon, float(p.relative_altitude_m)

        telemetry.subscribe_position(guarded("position", position))
        telemetry.subscribe_battery(guarded("battery", battery))
        telemetry.subscribe_flight_mode(guarded("flight_mode", lambda m: str(m.name)))
        telemetry.subscribe_armed(guarded("armed", bool))

        def raw(name: str, *kinds: tuple[str, Callable[[dict[str, Any]], Any]]) -> None:
            """One subscription to ``name``, each ``(kind, convert)`` delivered from it."""

            def deliver(message: Any, _user_data: Any) -> None:
                if message.component_id not in (0, 1):  # MAV_COMP_ID_AUTOPILOT1 only
                    return
                try:
                    fields = json.loads(message.fields_json)
                except ValueError:  # never let an error escape into MAVSDK's thread
                    logger.warning("system %d: unreadable %s", self.system_id, name)
                    return
                for kind, convert in kinds:
                    guarded(kind, convert)(fields, None)

            direct.subscribe_message(name, deliver)

        def landed(f: dict[str, Any]) -> str:
            state = int(f["landed_state"])
            return LANDED_STATES[state] if 0 <= state < len(LANDED_STATES) else "UNKNOWN"

        def prearm(f: dict[str, Any]) -> bool | None:
            if not int(f["onboard_control_sensors_present"]) & MAV_SYS_STATUS_PREARM_CHECK:
                return None
            return bool(int(f["onboard_control_sensors_health"]) & MAV_SYS_STATUS_PREARM_CHECK)

        raw("EXTENDED_SYS_STATE", ("landed_state", landed))
        raw("MISSION_CURRENT", ("current", lambda f: (int(f["seq"]), int(f.get("total", 0)))))
        raw("MISSION_ITEM_REACHED", ("reached", lambda f: int(f["seq"])))
        raw("STATUSTEXT", ("status_text", lambda f: (int(f["severity"]), str(f["text"]).strip())))
        raw("GPS_RAW_INT", ("gps_fix", lambda f: int(f["fix_type"])))
        raw("SYS_STATUS", ("prearm", prearm))

        def velocity(f: dict[str, Any]) -> tuple[float, float] | None:
            if int(f["lat"]) == 0 and int(f["lon"]) == 0:
                return None  # no fix: its velocity is no measurement either
            return float(f["vx"]) / 100.0, float(f["vy"]) / 100.0  # cm/s north, east

        def position_heading(f: dict[str, Any]) -> float | None:
            hdg = int(f["hdg"])
            return None if hdg == HEADING_UNKNOWN else hdg / 100.0  # centidegrees

        def wind_from(f: dict[str, Any]) -> tuple[float, float] | None:
            # ``direction``: where the wind comes from, degrees (ArduPilot: -180..180);
            # it blows the other way. Exactly calm is ArduPilot not estimating (a copter
            # without drag fusion sends its zero wind states): no estimate, not calm.
            speed, bearing = _number(f, "speed"), math.radians(_number(f, "direction"))
            if speed == 0.0:
                return None
            return -speed * math.cos(bearing), -speed * math.sin(bearing)

        def wind_cov(f: dict[str, Any]) -> tuple[float, float] | None:
            north, east = _number(f, "wind_x"), _number(f, "wind_y")
            return None if math.isnan(north) or math.isnan(east) else (north, east)

        def airspeed(f: dict[str, Any]) -> float | None:
            value = _number(f, "airspeed")
            return None if math.isnan(value) else value

        raw("GLOBAL_POSITION_INT", ("velocity", velocity), ("heading", position_heading))
        raw("VFR_HUD", ("heading", lambda f: _number(f, "heading")), ("airspeed", airspeed))
        raw("HEARTBEAT", ("vehicle_type", lambda f: int(f["type"])))
        raw("WIND", ("wind", wind_from))
        raw("WIND_COV", ("wind", wind_cov))

    def request_telemetry(self, rate_hz: float) -> None:
        """Ask for every message :meth:`watch` reports, ``rate_hz`` times a second.

        ``MAV_CMD_SET_MESSAGE_INTERVAL`` per message (PX4 and ArduPilot), and for
        ArduPilot also ``REQUEST_DATA_STREAM`` for the groups holding them: ArduPilot
        streams nothing on a link until a ground station asks (its ``SRn_`` rates
        default to 0 on most links). Sent without waiting: a refusal is logged, and
        the fleet notices what still does not arrive.
        """
        from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkMessage

        direct = self._direct_plugin()
        sid = self.system_id
        if self.is_ardupilot:
            for stream in ARDUPILOT_STREAMS:
                request = {
                    "target_system": sid,
                    "target_component": 1,
                    "req_stream_id": stream,
                    "req_message_rate": max(round(rate_hz), 1),
                    "start_stop": 1,
                }
                direct.send_message(
                    MavlinkMessage("REQUEST_DATA_STREAM", 0, 0, sid, 1, json.dumps(request))
                )
        interval_us = round(1e6 / rate_hz)
        for name, msgid in STREAMS.items():
            fields: dict[str, Any] = {
                "target_system": sid,
                "target_component": 1,
                "command": MAV_CMD_SET_MESSAGE_INTERVAL,
                "confirmation": 0,
                **{f"param{i}": 0.0 for i in range(1, 8)},
                "param1": float(msgid),
                "param2": float(interval_us),
            }

            def answered(result: Any, ack: Any, _ud: Any, name: str = name) -> None:
                try:
                    code = json.loads(ack.fields_json).get("result") if ack.fields_json else None
                except ValueError:
                    code = None
                if code != 0:
                    logger.info(
                        "system %d: rate of %s not set (%s, MAV_RESULT %s)",
                        sid,
                        name,
                        getattr(result, "name", result),
                        code,
                    )

            direct.send_command_async(
                MavlinkMessage("COMMAND_LONG", 0, 0, sid, 1, json.dumps(fields)), answered
            )

    def arm(self) -> None:
        """Arm the vehicle (raises ``SwarmSearchError`` if it refuses or does not answer)."""
        action = self._action_plugin()
        self._command("arm", action.arm_async)

    def disarm(self) -> None:
        """Disarm (on the ground; raises ``SwarmSearchError`` if it refuses)."""
        self._command("disarm", self._action_plugin().disarm_async)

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
        self._cancelled.set()
        try:
            self._mission.cancel_mission_upload()
        except Exception as err:  # no transfer, or it ended meanwhile
            logger.debug("cancel_mission_upload: %s", err)

    def _telemetry_plugin(self) -> Any:
        if getattr(self, "_telemetry", None) is None:
            from mavsdk.plugins.telemetry.telemetry import Telemetry

            self._telemetry = Telemetry(self._system)
        return self._telemetry

    def _direct_plugin(self) -> Any:
        if getattr(self, "_direct", None) is None:
            from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirect

            self._direct = MavlinkDirect(self._system)
        return self._direct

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
