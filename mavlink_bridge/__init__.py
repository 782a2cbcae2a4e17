"""MAVLink 2 over UDP for the simulated flying wing (the only package that imports pymavlink).

The runner builds a :class:`MavlinkBridge` with an object implementing
:class:`Vehicle` and calls :meth:`MavlinkBridge.tick` each control tick with a
:class:`VehicleTelemetry`.  See docs/mavlink.md for what is sent, accepted and
refused.
"""

from mavlink_bridge.bridge import (
    DEFAULT_ENDPOINTS,
    DEFAULT_GCS_TIMEOUT_S,
    FS_TIMEOUT_PARAM,
    BridgeConfig,
    MavlinkBridge,
)
from mavlink_bridge.logs import LogFiles
from mavlink_bridge.transport import SIGNING_KEY_ENV, EndpointSpec, load_signing_key
from mavlink_bridge.types import (
    MISSION_KINDS,
    MODES,
    BatteryStatus,
    BridgeCounters,
    FailureRequest,
    FenceStatus,
    FenceVehicle,
    FenceZoneData,
    MissionItem,
    ParamInfo,
    RallyPointData,
    Result,
    SetpointRequest,
    Severity,
    SimTruth,
    Vehicle,
    VehicleTelemetry,
)

__all__ = [
    "DEFAULT_ENDPOINTS",
    "DEFAULT_GCS_TIMEOUT_S",
    "FS_TIMEOUT_PARAM",
    "MISSION_KINDS",
    "MODES",
    "SIGNING_KEY_ENV",
    "BatteryStatus",
    "BridgeConfig",
    "BridgeCounters",
    "EndpointSpec",
    "FailureRequest",
    "FenceStatus",
    "FenceVehicle",
    "FenceZoneData",
    "LogFiles",
    "MavlinkBridge",
    "MissionItem",
    "ParamInfo",
    "RallyPointData",
    "Result",
    "SetpointRequest",
    "Severity",
    "SimTruth",
    "Vehicle",
    "VehicleTelemetry",
    "load_signing_key",
]
