"""DJI WPML missions (``.kmz``) for DJI Pilot 2: one per flying UAV.

A KMZ is a zip holding ``wpmz/template.kml`` (the editable template) and
``wpmz/waylines.wpml`` (what the aircraft executes), both KML 2.2 with DJI's WPML
extension namespace. Heights are relative to the take-off point; after the last
waypoint the aircraft goes home (``finishAction goHome``), and on a lost RC link it
goes back too, at :data:`RTH_HEIGHT` above the take-off point at least (or the flight
altitude if higher). The aircraft model is :data:`DRONE` (Mavic 3 Enterprise) with its
camera :data:`PAYLOAD`; DJI Pilot 2 asks to convert a mission made for another model.

Via-points of routed legs (around no-fly zones) are plain waypoints; every visited
waypoint gets an action group that takes a photo on arrival, and the first one also
points the gimbal straight down (-90°).

goes back too. The aircraft model is :data:`DRONE` (Mavic 3 Enterprise); DJI Pilot 2
asks to convert a mission made for another model.

Each UAV flies at its planned speed (``speeds[k]``: ``autoFlightSpeed``,
``globalTransitionalSpeed`` and every ``waypointSpeed``); a speed outside the model's
waypoint range (1-15 m/s for the M3E family) is refused rather than clipped, since the
plan's times would no longer hold. Turns pass through the waypoints on a continuous
curve (``toPointAndPassWithContinuityCurvature``, legs kept as straight as possible with
``useStraightLine`` 1), as DJI Pilot 2 writes them: the aircraft does not stop at each
waypoint, which no tour time counts. It stops only at the first and the last waypoint
(``toPointAndStopWithContinuityCurvature``), where its route starts and ends.
"""

from __future__ import annotations

import io
import time
import xml.etree.ElementTree as ET
import zipfile

import numpy as np

from swarmsearch.errors import SwarmSearchError
from swarmsearch.export._common import geo_frame, uav_name, uav_speed
from swarmsearch.geo import flown_path
from swarmsearch.plan import Plan
from swarmsearch.vehicles.mission import flying_uavs, mission_points

KML_NS = "http://www.opengis.net/kml/2.2"
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
#: ``(droneEnumValue, droneSubEnumValue)``: 77/0 is the Mavic 3E (M30 is 67/0, M3D 91/0).
DRONE = (77, 0)
#: Height in metres the aircraft climbs to before flying to the first waypoint.
TAKEOFF_SECURITY_HEIGHT = 20.0
#: ``(payloadEnumValue, payloadPositionIndex)``: 66 is the Mavic 3E camera, on the main gimbal.
PAYLOAD = (66, 0)
#: Lowest return-to-home height in metres above the take-off point.
RTH_HEIGHT = 60.0
#: Waypoint speed range of the aircraft model in m/s (WPML ``autoFlightSpeed``: 1-15).
SPEED_RANGE = (1.0, 15.0)
#: Turn mode of the waypoints between the first and the last: fly through on a curve.
TURN_MODE = "toPointAndPassWithContinuityCurvature"
#: Turn mode of the first and the last waypoint: the route starts and ends there.
END_TURN_MODE = "toPointAndStopWithContinuityCurvature"


def dji_speed(plan: Plan, k: int) -> float:
    """UAV ``k``'s planned speed, refused when the aircraft model cannot fly it.

    Raises
    ------
    SwarmSearchError
        If the speed is outside :data:`SPEED_RANGE`.
    """
    speed = uav_speed(plan, k)
    lo, hi = SPEED_RANGE
    if not lo <= speed <= hi:
        raise SwarmSearchError(
            f"UAV {k + 1}: planned speed {speed:g} m/s is outside the DJI Mavic 3 Enterprise's "
            f"waypoint speed range {lo:g}-{hi:g} m/s; plan it with a speed in that range"
        )
    return speed


def _turn_mode(i: int, count: int) -> str:
    return END_TURN_MODE if i in (0, count - 1) else TURN_MODE


def _k(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    child = ET.SubElement(parent, f"{{{KML_NS}}}{tag}")
    child.text = text
    return child


def _w(parent: ET.Element, tag: str, text: object = None) -> ET.Element:
    child = ET.SubElement(parent, f"{{{WPML_NS}}}{tag}")
    if text is not None:
        child.text = str(text)
    return child


def _num(value: float) -> str:
    return f"{value:.6g}" if abs(value) < 1e6 else f"{value:.1f}"


def _mission_config(doc: ET.Element, speed: float, altitude: float = RTH_HEIGHT) -> None:
    config = _w(doc, "missionConfig")
    _w(config, "flyToWaylineMode", "safely")
    _w(config, "finishAction", "goHome")
    _w(config, "exitOnRCLost", "executeLostAction")
    _w(config, "executeRCLostAction", "goBack")
    _w(config, "takeOffSecurityHeight", _num(TAKEOFF_SECURITY_HEIGHT))
    _w(config, "globalTransitionalSpeed", _num(speed))
    _w(config, "globalRTHHeight", _num(max(RTH_HEIGHT, altitude)))
    drone = _w(config, "droneInfo")
    _w(drone, "droneEnumValue", DRONE[0])
    _w(drone, "droneSubEnumValue", DRONE[1])
    payload = _w(config, "payloadInfo")
    _w(payload, "payloadEnumValue", PAYLOAD[0])
    _w(payload, "payloadPositionIndex", PAYLOAD[1])


def _document(author: bool) -> tuple[ET.Element, ET.Element]:
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _k(root, "Document")
    if author:
        now = str(int(time.time() * 1000))
        _w(doc, "author", "swarmsearch")
        _w(doc, "createTime", now)
        _w(doc, "updateTime", now)
    return root, doc


def _point(parent: ET.Element, lon: float, lat: float, index: int) -> ET.Element:
    mark = _k(parent, "Placemark")
    _k(_k(mark, "Point"), "coordinates", f"{lon!r},{lat!r}")
    _w(mark, "index", index)
    return mark


def template_kml(plan: Plan, k: int) -> ET.Element:
    """The ``template.kml`` of UAV ``k``."""
    frame = geo_frame(plan)
    speed, h = dji_speed(plan, k), frame.altitude
    root, doc = _document(author=True)
    _mission_config(doc, speed, h)
    folder = _k(doc, "Folder")
    _w(folder, "templateType", "waypoint")
    _w(folder, "templateId", 0)
    sys_param = _w(folder, "waylineCoordinateSysParam")
    _w(sys_param, "coordinateMode", "WGS84")
    _w(sys_param, "heightMode", "relativeToStartPoint")
    _w(folder, "autoFlightSpeed", _num(speed))
    _w(folder, "globalHeight", _num(h))
    _w(folder, "caliFlightEnable", 0)
    _w(folder, "gimbalPitchMode", "manual")
    heading = _w(folder, "globalWaypointHeadingParam")
    _w(heading, "waypointHeadingMode", "followWayline")
    _w(folder, "globalWaypointTurnMode", TURN_MODE)
    _w(folder, "globalUseStraightLine", 1)
    param = _w(folder, "payloadParam")
    _w(param, "payloadPositionIndex", PAYLOAD[1])
    lonlat, visits = _lonlat(plan, k)
    heights = frame.heights(mission_points(plan, k)[0])  # above the take-off point
    for i, (lon, lat) in enumerate(lonlat):
        mark = _point(folder, lon, lat, i)
        _w(mark, "height", _num(float(heights[i])))
        _w(mark, "useGlobalHeight", int(frame.terrain is None))
        for flag in ("useGlobalSpeed", "useGlobalHeadingParam"):
            _w(mark, flag, 1)
        ends = _turn_mode(i, len(lonlat)) != TURN_MODE
        _w(mark, "useGlobalTurnParam", 0 if ends else 1)
        if ends:
            turn = _w(mark, "waypointTurnParam")
            _w(turn, "waypointTurnMode", END_TURN_MODE)
            _w(turn, "waypointTurnDampingDist", 0)
        _w(mark, "useStraightLine", 1)
        _actions(mark, i, visits)
    return root


def _actions(mark: ET.Element, i: int, visits: np.ndarray) -> None:
    """The camera actions of waypoint ``i``: a photo at a visit (none at a via-point);
    the first visit points the gimbal down first."""
    if not visits[i]:
        return
    group = _w(mark, "actionGroup")
    _w(group, "actionGroupId", i)
    _w(group, "actionGroupStartIndex", i)
    _w(group, "actionGroupEndIndex", i)
    _w(group, "actionGroupMode", "sequence")
    _w(_w(group, "actionTrigger"), "actionTriggerType", "reachPoint")
    steps = ["takePhoto"]
    if i == int(np.argmax(visits)):
        steps.insert(0, "gimbalRotate")
    for n, func in enumerate(steps):
        action = _w(group, "action")
        _w(action, "actionId", n)
        _w(action, "actionActuatorFunc", func)
        param = _w(action, "actionActuatorFuncParam")
        if func == "gimbalRotate":
            for tag, value in (
                ("gimbalHeadingYawBase", "aircraft"),
                ("gimbalRotateMode", "absoluteAngle"),
                ("gimbalPitchRotateEnable", 1),
                ("gimbalPitchRotateAngle", -90),
                ("gimbalRollRotateEnable", 0),
                ("gimbalRollRotateAngle", 0),
                ("gimbalYawRotateEnable", 0),
                ("gimbalYawRotateAngle", 0),
                ("gimbalRotateTimeEnable", 0),
                ("gimbalRotateTime", 0),
            ):
                _w(param, tag, value)
        _w(param, "payloadPositionIndex", PAYLOAD[1])


def waylines_wpml(plan: Plan, k: int) -> ET.Element:
    """The ``waylines.wpml`` of UAV ``k``."""
    frame = geo_frame(plan)
    speed, h = dji_speed(plan, k), frame.altitude
    root, doc = _document(author=False)
    _mission_config(doc, speed, h)
    folder = _k(doc, "Folder")
    _w(folder, "templateId", 0)
    _w(folder, "executeHeightMode", "relativeToStartPoint")
    _w(folder, "waylineId", 0)
    inst = plan.instance
    path, _ = flown_path(inst, inst.coords[np.asarray(plan.tours[k], dtype=np.intp)])
    distance = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    _w(folder, "distance", _num(distance))
    # seconds along the flown track at the UAV's speed in the instance's wind (no overheads)
    legs = inst.leg_times(path[:-1], path[1:], k) if len(path) > 1 else np.zeros(0)
    _w(folder, "duration", _num(float(legs.sum())))
    _w(folder, "autoFlightSpeed", _num(speed))
    lonlat, visits = _lonlat(plan, k)
    heights = frame.heights(mission_points(plan, k)[0])
    for i, (lon, lat) in enumerate(lonlat):
        mark = _point(folder, lon, lat, i)
        _w(mark, "executeHeight", _num(float(heights[i])))
        _w(mark, "waypointSpeed", _num(speed))
        heading = _w(mark, "waypointHeadingParam")
        _w(heading, "waypointHeadingMode", "followWayline")
        turn = _w(mark, "waypointTurnParam")
        _w(turn, "waypointTurnMode", _turn_mode(i, len(lonlat)))
        _w(turn, "waypointTurnDampingDist", 0)
        _w(mark, "useStraightLine", 1)
        _actions(mark, i, visits)
    return root


def _lonlat(plan: Plan, k: int) -> tuple[list[tuple[float, float]], np.ndarray]:
    """UAV ``k``'s waypoints (via-points included) in lon/lat and which are visits."""
    frame = geo_frame(plan)
    points, visits = mission_points(plan, k)
    return [(float(lon), float(lat)) for lon, lat in frame.to_lonlat(points)], visits


def _xml(root: ET.Element) -> bytes:
    ET.register_namespace("", KML_NS)
    ET.register_namespace("wpml", WPML_NS)
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def kmz(plan: Plan, k: int) -> bytes:
    """The ``.kmz`` archive of UAV ``k``."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("wpmz/template.kml", _xml(template_kml(plan, k)))
        archive.writestr("wpmz/waylines.wpml", _xml(waylines_wpml(plan, k)))
    return buffer.getvalue()


def render(plan: Plan, stem: str) -> dict[str, bytes]:
    """One ``.kmz`` file per flying UAV."""
    return {uav_name(stem, k, ".kmz"): kmz(plan, k) for k in flying_uavs(plan)}
