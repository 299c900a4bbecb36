"""Mode and arming commands to an ArduPilot Rover (or the mock), with COMMAND_ACK waits."""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import ardupilotmega

from companion.link import CommandFailed, Link

mavlink = ardupilotmega
log = logging.getLogger(__name__)

#: ArduPilot Rover custom mode numbers
ROVER_MODES = {"MANUAL": 0, "ACRO": 1, "STEERING": 3, "HOLD": 4, "LOITER": 5, "FOLLOW": 6,
               "SIMPLE": 7, "AUTO": 10, "RTL": 11, "SMART_RTL": 12, "GUIDED": 15,
               "INITIALISING": 16}
MODE_NAMES = {v: k for k, v in ROVER_MODES.items()}
HOLD = ROVER_MODES["HOLD"]
AUTO = ROVER_MODES["AUTO"]


def mode_name(custom_mode: int) -> str:
    """The Rover mode name of a HEARTBEAT custom_mode (or MODE<n>)."""
    return MODE_NAMES.get(custom_mode, f"MODE{custom_mode}")


def is_armed(heartbeat) -> bool:
    """The armed flag of a HEARTBEAT."""
    return bool(heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


class Control:
    """Set modes, arm, and say things (STATUSTEXT) over one `Link`."""

    def __init__(self, link: Link, timeout_s: float = 1.5, retries: int = 3,
                 telemetry=None) -> None:
        self.link = link
        self.timeout_s = timeout_s
        self.retries = retries
        self.telemetry = telemetry

    def set_mode(self, custom_mode: int) -> None:
        """MAV_CMD_DO_SET_MODE (param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = mode).

        Raises CommandFailed when refused or not acknowledged.
        """
        self.link.command_long(mavlink.MAV_CMD_DO_SET_MODE,
                               (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode),
                               timeout_ap_s=self.timeout_s, retries=self.retries)
        log.info("mode %s requested", mode_name(custom_mode))
        if self.telemetry is not None:  # accepted: believe it until the next heartbeat says
            self.telemetry.custom_mode = custom_mode
            self.telemetry.mode = mode_name(custom_mode)

    def try_set_mode(self, custom_mode: int) -> bool:
        """`set_mode` that logs instead of raising; True when acknowledged."""
        try:
            self.set_mode(custom_mode)
            return True
        except CommandFailed as exc:
            log.warning("mode %s: %s", mode_name(custom_mode), exc)
            return False

    def arm(self, arm: bool = True) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM; raises CommandFailed when refused."""
        self.link.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1 if arm else 0,),
                               timeout_ap_s=self.timeout_s, retries=self.retries)
        log.info("%s requested", "arm" if arm else "disarm")
        if self.telemetry is not None:
            self.telemetry.armed = arm

    def say(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        """A STATUSTEXT from the companion (also logged)."""
        log.warning("STATUSTEXT: %s", text)
        self.link.statustext(text, severity)
