"""The parameter, mission and file-transfer (MAVFTP) services, and TIMESYNC: one handler per
message, in ``HANDLERS`` (message id -> function of the vehicle and the message).

Parameters are read, listed and set as ArduPilot does: the PARAM_VALUE is the acknowledgement,
with the old value when a set is refused. The mission is uploaded and downloaded as ArduPlane
does (``mission.py``: home as item 0); fence and rally uploads are refused (NO_SPACE). MAVFTP
answers every request with a NAK (no file system), so that ground stations fall back to the
plain protocols.
A mission item with ``current = 2`` is a ground station's GUIDED go-to (MAVProxy's ``guided``):
in GUIDED it moves the target point, as a DO_REPOSITION does; elsewhere it is an error.
"""

from __future__ import annotations

from collections.abc import Callable

from sim_bridge.sitl.commands import alt_amsl
from sim_bridge.sitl.handler_context import HandlerContext
from sim_bridge.sitl.mission import CAPACITY, StoredItem
from sim_bridge.sitl.transport import mavlink


_FTP_NAK = 129
_FTP_OPEN_FILE_RO = 4
_FTP_ERR_FILE_NOT_FOUND = 10
_FTP_ERR_UNKNOWN_COMMAND = 7


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\0", 1)[0]


def _send_param(v: HandlerContext, idx: int) -> None:
    p = v.params.at(idx)
    v.send(v.enc.param_value_encode(p.name.encode(), p.current(), p.mav_type, len(v.params), idx))


def _param_request_list(v: HandlerContext, msg) -> None:
    for i in range(len(v.params)):
        _send_param(v, i)


def _param_request_read(v: HandlerContext, msg) -> None:
    idx = msg.param_index if msg.param_index >= 0 else v.params.index_of(_param_name(msg.param_id))
    if idx is None or v.params.at(idx) is None:
        v.counter.count("bad_param", f"PARAM_REQUEST_READ {msg.param_id!r}/{msg.param_index}")
        return
    _send_param(v, idx)


def _param_set(v: HandlerContext, msg) -> None:
    name = _param_name(msg.param_id)
    reason = v.params.set(name, float(msg.param_value))
    if reason is not None:
        v.counter.count("bad_param", f"PARAM_SET {name}={msg.param_value}: {reason}")
        v.statustext(mavlink.MAV_SEVERITY_WARNING, f"PARAM_SET {name}: {reason}")
    idx = v.params.index_of(name)
    if idx is not None:
        _send_param(v, idx)  # the PARAM_VALUE is the acknowledgement (old value if refused)


def _mission_request_list(v: HandlerContext, msg) -> None:
    count = v.mission.count if msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION else 0
    v.send(v.enc.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), count, msg.mission_type))


def _mission_ack(v: HandlerContext, msg, result: int) -> None:
    v.send(v.enc.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                    getattr(msg, "mission_type", 0)))


def _request_item(v: HandlerContext) -> None:
    """Ask the uploading ground station for the next item, with MISSION_REQUEST as ArduPlane does."""
    up = v.mission.upload
    v.send(v.enc.mission_request_encode(up.system, up.component, up.next_seq, mavlink.MAV_MISSION_TYPE_MISSION))


def _mission_count(v: HandlerContext, msg) -> None:
    if msg.mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
        _mission_ack(v, msg, mavlink.MAV_MISSION_NO_SPACE)  # no fence, no rally points
        return
    if msg.count == 0:
        v.mission.clear()
        _mission_ack(v, msg, mavlink.MAV_MISSION_ACCEPTED)
        return
    refused = v.mission.begin_upload(msg.get_srcSystem(), msg.get_srcComponent(), msg.count, v.clock.sim_s)
    if refused is not None:
        v.statustext(mavlink.MAV_SEVERITY_WARNING, f"Only {CAPACITY} items are supported")
        _mission_ack(v, msg, refused)
        return
    _request_item(v)


def _mission_clear_all(v: HandlerContext, msg) -> None:
    if msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
        v.mission.clear()
    _mission_ack(v, msg, mavlink.MAV_MISSION_ACCEPTED)


def mission_upload_step(v: HandlerContext) -> None:
    """Ask again for the item an upload waits for, or end the upload as timed out."""
    up = v.mission.upload
    due = v.mission.due(v.clock.sim_s)
    if due == "request":
        _request_item(v)
    elif due == "cancel":
        v.send(v.enc.mission_ack_encode(up.system, up.component, mavlink.MAV_MISSION_OPERATION_CANCELLED,
                                        mavlink.MAV_MISSION_TYPE_MISSION))


def _mission_request(v: HandlerContext, msg) -> None:
    """Item ``seq`` as MISSION_ITEM_INT or MISSION_ITEM as asked: item 0 is home (a NAV_WAYPOINT,
    MAV_FRAME_GLOBAL, altitude above mean sea level); beyond the mission, MAV_MISSION_ERROR."""
    if msg.mission_type != mavlink.MAV_MISSION_TYPE_MISSION or not 0 <= msg.seq <= len(v.mission.items):
        _mission_ack(v, msg, mavlink.MAV_MISSION_ERROR)
        return
    if msg.seq == 0:
        home = v.config.home
        item = StoredItem(mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 1, (0.0, 0.0, 0.0, 0.0),
                          int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7)), home.alt_m)
    else:
        item = v.mission.items[msg.seq - 1]
    head = (msg.get_srcSystem(), msg.get_srcComponent(), msg.seq, item.frame, item.command, 0, item.autocontinue,
            *item.params)
    if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT:
        v.send(v.enc.mission_item_int_encode(*head, item.x, item.y, item.z, mavlink.MAV_MISSION_TYPE_MISSION))
    else:
        v.send(v.enc.mission_item_encode(*head, item.x * 1e-7, item.y * 1e-7, item.z, mavlink.MAV_MISSION_TYPE_MISSION))


GUIDED_GO_TO = 2  # MISSION_ITEM(_INT).current: "a guided mode waypoint, not for the mission"


def _mission_item(v: HandlerContext, msg) -> None:
    if msg.current != GUIDED_GO_TO:  # an item of the upload under way; with none, nothing takes it
        if v.mission.upload is not None and msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
            _upload_item(v, msg)
        return
    scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
    lat, lon = msg.x * scale, msg.y * scale
    alt = alt_amsl(v, msg.frame, msg.z)
    if not v.flight.in_guided() or alt is None or not (-90 <= lat <= 90 and -180 <= lon <= 180):
        _mission_ack(v, msg, mavlink.MAV_MISSION_ERROR)
        return
    v.flight.reposition(lat, lon, alt, None)
    _mission_ack(v, msg, mavlink.MAV_MISSION_ACCEPTED)


def _upload_item(v: HandlerContext, msg) -> None:
    result = v.mission.take(msg, v.clock.sim_s)
    if result is None:
        _request_item(v)
        return
    _mission_ack(v, msg, result)
    if result == mavlink.MAV_MISSION_ACCEPTED:
        v.statustext(mavlink.MAV_SEVERITY_INFO, "Flight plan received")


def _timesync(v: HandlerContext, msg) -> None:
    if msg.tc1 == 0:
        v.send(v.enc.timesync_encode(int(v.clock.sim_s * 1e9), msg.ts1))


def _file_transfer_protocol(v: HandlerContext, msg) -> None:
    p = bytes(msg.payload)
    seq = (p[0] | (p[1] << 8)) if len(p) >= 2 else 0
    session, opcode = (p[2], p[3]) if len(p) >= 4 else (0, 0)
    error = _FTP_ERR_FILE_NOT_FOUND if opcode == _FTP_OPEN_FILE_RO else _FTP_ERR_UNKNOWN_COMMAND
    reply = bytes([(seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF, session, _FTP_NAK, 1, opcode, 0, 0,
                   0, 0, 0, 0, error])
    v.send(v.enc.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                               list(reply.ljust(251, b"\0"))))


HANDLERS: dict[int, Callable[[HandlerContext, object], None]] = {
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: _param_request_list,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ: _param_request_read,
    mavlink.MAVLINK_MSG_ID_PARAM_SET: _param_set,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: _mission_request_list,
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT: _mission_count,
    mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: _mission_clear_all,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST: _mission_request,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT: _mission_request,
    mavlink.MAVLINK_MSG_ID_MISSION_ITEM: _mission_item,
    mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT: _mission_item,
    mavlink.MAVLINK_MSG_ID_TIMESYNC: _timesync,
    mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: _file_transfer_protocol,
}
