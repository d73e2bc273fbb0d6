"""The sections for what surrounds the runtime: the simulated plant, the Zenoh
network, remote commands and the serial link to the robot's microcontroller."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from virgort.config.base import Section


class SimConfig(Section):
    """The simulated plant."""

    physics_hz: float = Field(200.0, gt=0, le=5000, description="Integration rate, Hz.")
    mag_hz: float = Field(80.0, gt=0, le=1000, description="Magnetometer output data rate, Hz.")
    pose_hz: float = Field(100.0, gt=0, le=1000, description="Pose (motion capture) rate, Hz.")
    mag_noise_ut: float = Field(3.0, ge=0, description="Magnetometer noise, 1σ per axis, µT.")
    pose_noise_m: float = Field(0.0005, ge=0, description="Pose position noise, 1σ, m.")
    yaw_noise_deg: float = Field(0.2, ge=0, description="IMU yaw noise, 1σ, deg.")
    earth_field_ut: tuple[float, float, float] = Field(
        (30.0, 0.0, -40.0), description="Earth field in the world frame (x, y, z), µT."
    )
    motor_accel_mps2: float = Field(
        2.0, gt=0, description="Fastest change of wheel speed the motors manage, m/s²."
    )
    tumble_speed_mps: float = Field(
        0.045, gt=0, description="The ball's true stability speed (tumble needs more), m/s."
    )
    tumble_decel_mps2: float = Field(
        0.5, gt=0, description="Deceleration above the stability speed that tumbles it, m/s²."
    )
    watchdog_s: float = Field(
        0.2, gt=0, le=2.0,
        description="Stop the wheels when no drive command came for this long, s.",
    )
    watchdog: bool = Field(
        True, description="The plant's own wheel watchdog (the mock firmware keeps its own "
        "and turns this one off, as on the hardware)."
    )
    watchdog_decel_mps2: float = Field(
        0.3, gt=0,
        description="Deceleration of a watchdog stop while above the stability speed, m/s².",
    )
    seed: int = Field(1, ge=0, le=2**63 - 1, description="Random seed for noise (≥ 0).")
    status_hz: float = Field(
        10.0, gt=0, le=1000, description="Plant status rate (edges are also sent at once), Hz."
    )
    trace_hz: float = Field(
        20.0, gt=0, le=1000, description="Rate of the recorded (t, x, y, yaw, v) trace, Hz."
    )
    field_cutoff_m: float = Field(
        0.35, gt=0,
        description="Obstacles farther than this from the sensor add no field (speed), m.",
    )
    field_floor_ut: float = Field(
        0.3, ge=0,
        description="Obstacles whose field at the sensor would be below this are skipped, µT.",
    )
    field_model: Literal["model", "model_exact", "law", "auto"] = Field(
        "model",
        description="Obstacle field: `model` (virgort.magnetics, tabulated), `model_exact` "
        "(evaluated every sample), `law` (eq. 6 approximation); `auto`, an older name, "
        "means `model`.",
    )


class ZenohConfig(Section):
    """How to reach the Zenoh network. Defaults keep every packet on loopback."""

    mode: Literal["peer", "client", "router"] = Field("peer", description="Zenoh session mode.")
    connect: tuple[str, ...] = Field(
        (), description="Endpoints to connect to (empty: use discovery_endpoint)."
    )
    listen: tuple[str, ...] = Field(
        (), description="Endpoints to listen on (empty: use discovery_endpoint)."
    )
    discovery_endpoint: str = Field(
        "tcp/127.0.0.1:7447",
        description="With no listen/connect set, the first process listens here and the "
        "others listen on 127.0.0.1:0 and connect to it (gossip does the rest).",
    )
    multicast_scouting: bool = Field(
        False, description="Zenoh multicast scouting (off: it would leave the loopback)."
    )
    gossip_scouting: bool = Field(
        True, description="Peers tell each other about peers (finds all from one endpoint)."
    )
    lease_ms: int = Field(
        1000, ge=100, le=60_000,
        description="Link lease: a frozen peer is seen after about this (at most a minute), ms.",
    )
    tx_queue_batches: int = Field(
        16, ge=1, le=64,
        description="Batches a link may queue for sending at data priority (Zenoh's "
        "default 2 drops samples when a busy machine delays the sender ~10 ms).",
    )
    config_file: str | None = Field(None, description="A Zenoh JSON5 config loaded first.")


class CommandsConfig(Section):
    """Remote commands."""

    rate_limit_hz: float = Field(50.0, gt=0, description="Sustained command rate allowed, Hz.")
    burst: int = Field(20, ge=1, description="Commands allowed in a burst.")
    max_waypoints: int = Field(1000, ge=1, description="Longest waypoint list accepted.")
    bounds_m: float = Field(
        100.0, gt=0, description="Waypoints must satisfy |x|, |y| ≤ this, m."
    )
    status_hz: float = Field(5.0, gt=0, description="Status publication rate, Hz.")
    max_payload_bytes: int = Field(
        65536, ge=64, description="Larger command payloads are refused unparsed, bytes."
    )
    reply_timeout_s: float = Field(
        3.0, gt=0, description="How long `virgort cmd` waits for a reply, s."
    )


class SerialConfig(Section):
    """The serial link to the robot's microcontroller."""

    port: str | None = Field(None, description="Serial device, e.g. /dev/ttyACM0.")
    baud: int = Field(115200, gt=0, description="Baud rate.")
    watchdog_s: float = Field(
        0.2, gt=0, le=2.0,
        description="Firmware stops the wheels after this long without a command, s.",
    )
    heartbeat_hz: float = Field(20.0, gt=0, description="Bridge heartbeat rate, Hz.")
    reconnect_s: float = Field(0.5, gt=0, description="Wait between reconnect attempts, s.")
    command_timeout_s: float = Field(
        0.2, gt=0, le=2.0,
        description="Bridge sends zero wheels when Zenoh sent no command for, s.",
    )
    odom_hz: float = Field(50.0, gt=0, le=1000, description="Firmware odometry frame rate, Hz.")
    status_hz: float = Field(10.0, gt=0, le=1000, description="Firmware status frame rate, Hz.")
    bridge_status_hz: float = Field(
        10.0, gt=0, le=1000, description="Bridge PlantStatus publication rate, Hz."
    )
