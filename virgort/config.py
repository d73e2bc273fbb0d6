"""The configuration: one pydantic model per component, loaded from TOML.

Defaults are the paper's hardware (Table 2) and `docs/design-decisions.md`.
`config/virgo.toml` is generated from these models (`virgort config show`), so
every key there is documented here once. Keys carry their unit in the name; values are
SI inside the program except where the name says otherwise (`_deg`, `_ut`, `_cm`).

Load order: built-in defaults < `--config FILE` < each `--set section.key=value`.

Types are strict everywhere a user gives a value (files, `--set`, a scenario's `[set]`,
`config.set` over Zenoh): a string or a boolean is not a number, a number is not a
boolean; an integer is a valid float. Distances that steer the robot are at most
`MAX_STEER_M`; every maximum input age (and the start-up grace) is at most 2 s.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from virgort.errors import ConfigError

# Longest look-ahead, waypoint zone, detour or slow-down distance, m. The robot is 6 cm
# across and the paper's arena about a metre; a steering distance of more than a few
# metres means nothing (a 1000 m waypoint zone counts every goal as reached at once).
MAX_STEER_M = 5.0
# Longest input age, s (README: "the maximum input ages are capped at 2 s").
MAX_AGE_S = 2.0


class CrossFieldError(ValueError):
    """A combination of keys is wrong: `field` is the dotted key to fix, relative to the
    model that raised it (its section is prefixed when the error is reported)."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(message)


class Section(BaseModel):
    """Base of every config section: unknown keys are errors, values are immutable."""

    # NaN and infinities are never a setting: `gt=0` alone lets `inf` through, and an
    # infinite max age or speed would silently switch a safety off.
    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )


class RobotConfig(Section):
    """The VIRGO robot's mechanics (paper Table 2)."""

    shell_radius_m: float = Field(0.03, gt=0, description="Shell radius, m.")
    wheel_diameter_m: float = Field(0.010, gt=0, description="Drive wheel diameter, m.")
    track_m: float = Field(0.030, gt=0, description="Distance between the two wheels, m.")
    motor_max_rpm: float = Field(
        119.0, gt=0, description="Wheel speed limit after the 112:1 gearbox, rev/min."
    )

    @property
    def max_wheel_speed_mps(self) -> float:
        """Wheel surface speed at the motor's limit, m/s (≈ 0.062)."""
        return self.motor_max_rpm / 60.0 * math.pi * self.wheel_diameter_m

    @property
    def diameter_m(self) -> float:
        return 2.0 * self.shell_radius_m


class MagnetsConfig(Section):
    """The sensor assembly: two identical square magnets, N faces inward, sensor midway."""

    magnet: str = Field(
        "d", description="Catalogue name of the magnet (`virgort design catalog`)."
    )

    separation_m: float = Field(
        0.04, gt=0, description="Gap W between the two inner pole faces, m."
    )
    br_T: float = Field(
        1.32, gt=0, description="Remanence, T (1.32 reproduces the paper's Table 1)."
    )
    misalignment_deg: float = Field(
        0.0, ge=0, le=20, description="Tilt of the top magnet's axis (imperfection), deg."
    )
    misalignment_azimuth_deg: float = Field(
        0.0, ge=-180, le=180,
        description="Bearing toward which the tilted top magnet's axis leans, deg.",
    )
    sensor_offset_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="Magnetometer position error from the midpoint, m."
    )


class DetectorConfig(Section):
    """Obstacle detection from the calibrated field (sample − moving reference)."""

    window_samples: int = Field(
        80, ge=2, le=10000, description="Moving-window length for the reference field, samples."
    )
    lag_samples: int = Field(
        40, ge=0, le=10000,
        description="Newest samples kept out of the reference window, samples.",
    )
    smooth_samples: int = Field(
        6, ge=1, le=100, description="Samples averaged before thresholding (noise), samples."
    )
    alpha_samples: int = Field(
        16, ge=1, le=1000,
        description="Samples averaged for the reported approach angle α, samples.",
    )
    threshold_ut: float = Field(
        25.0, gt=0, description="|ΔB| above which a sample counts as an obstacle, µT."
    )
    release_ut: float = Field(
        15.0, gt=0, description="|ΔB| below which the flag clears (hysteresis), µT."
    )
    admit_ut: float = Field(
        12.0, gt=0,
        description="Smoothed |ΔB| at or above which a sample is kept out of the reference, µT.",
    )
    min_run: int = Field(
        3, ge=1, le=1000,
        description="Consecutive samples over threshold to raise the flag, samples.",
    )
    # ±90°: the whole half ahead. With ±60° a box met at a grazing angle (its face
    # seen at 60–80° off the heading) was never flagged and was side-swiped.
    frontal_sector_deg: float = Field(
        90.0, gt=0, le=180, description="Half-angle of the sector ahead that is gated in, deg."
    )
    fit_k_ut_cm3: float = Field(
        5200.0, gt=0, description="Distance law |ΔB| = k·D^-n: k in µT·cm^n (paper eq. 6)."
    )
    fit_n: float = Field(3.0, gt=0, description="Distance law exponent n (paper eq. 6), 1.")
    max_field_ut: float = Field(
        5000.0, gt=0,
        description="A reading beyond this on any axis is rejected as corrupt (the MAG3110 "
        "spans ±1000), µT.",
    )
    vertical_axis: bool = Field(
        False, description="Count the vertical component in |ΔB| (off: it only adds noise)."
    )
    compensate_yaw: bool = Field(
        True, description="Remove the Earth field's rotation in the body frame using IMU yaw."
    )
    earth_prior_ut: tuple[float, float] | None = Field(
        None,
        description="Horizontal Earth field in the world frame (x, y) trusted until turns "
        "reveal it, µT; unset: learnt from the first turns.",
    )
    earth_prior_weight_samples: float = Field(
        40.0, gt=0,
        description="Weight of earth_prior_ut, in samples of full yaw spread, samples.",
    )
    earth_bound_ut: float = Field(
        60.0, ge=0,
        description="Largest error of earth_prior_ut (its whole magnitude when unset): "
        "until turns reveal the split, detection allows for it, µT.",
    )
    noise_ut: float = Field(
        10.0, ge=0,
        description="Magnetometer noise assumed for the split's uncertainty, 1σ per axis, µT.",
    )
    earth_memory_samples: int = Field(
        24000, ge=100, le=10_000_000,
        description="Forgetting time of the body-fixed/world-fixed field split, samples.",
    )
    hold_max_samples: int = Field(
        800, ge=1,
        description="Maximum age of the reference, flags or not: when half its window is "
        "older than this, it is dropped and re-warms at the next unflagged sample (a lasting "
        "change of background, or a field absorbed while passing steel), samples.",
    )
    max_flag_samples: int = Field(
        2400, ge=1,
        description="A flag held longer than this re-bases the reference, samples.",
    )
    robot_sector_deg: float = Field(
        60.0, ge=0, le=90,
        description="A reading within this half-angle of straight *behind* is taken as "
        "another robot's magnet assembly ahead (its field points away from it), deg; "
        "0 turns this off.",
    )

    @model_validator(mode="after")
    def _hysteresis(self) -> DetectorConfig:
        if self.threshold_ut >= self.max_field_ut:
            raise CrossFieldError(
                "threshold_ut", f"{self.threshold_ut} µT must be below max_field_ut "
                f"({self.max_field_ut} µT): a larger change is never read, detection is off")
        if self.release_ut >= self.threshold_ut:
            raise CrossFieldError("release_ut", f"{self.release_ut} µT must be below "
                                  f"threshold_ut ({self.threshold_ut} µT)")
        if self.admit_ut >= self.threshold_ut:
            raise CrossFieldError("admit_ut", f"{self.admit_ut} µT must be below "
                                  f"threshold_ut ({self.threshold_ut} µT)")
        return self


class RatesConfig(Section):
    """Loop rates of the four tasks."""

    sensing_hz: float = Field(
        80.0, gt=0, le=1000,
        description="Expected magnetometer sample rate: sensing and detection run on every "
        "sample as it arrives, this is only the period the sensing task's timing statistics "
        "are measured against, Hz.",
    )
    commander_hz: float = Field(10.0, gt=0, le=1000, description="Waypoint commander, Hz.")
    controller_hz: float = Field(50.0, gt=0, le=1000, description="Trajectory controller, Hz.")
    drivetrain_hz: float = Field(100.0, gt=0, le=1000, description="Drivetrain, Hz.")


class ControllerConfig(Section):
    """Pure pursuit with the regulation that fits a ball (after Nav2 RPP)."""

    cruise_speed_mps: float = Field(
        0.03, gt=0,
        description="Forward speed while tracking, m/s (below the stability speed, so a "
        "routine stop may be abrupt, as in the paper's experiments).",
    )
    lookahead_min_m: float = Field(
        0.12, gt=0, le=MAX_STEER_M,
        description="L1, minimum look-ahead (2 × robot diameter), m.",
    )
    lookahead_max_m: float = Field(
        0.30, gt=0, le=MAX_STEER_M, description="L2, maximum look-ahead, m."
    )
    waypoint_zone_m: float = Field(
        0.02, gt=0, le=MAX_STEER_M,
        description="Radius around a waypoint inside which it counts as reached, m.",
    )
    min_turn_radius_m: float = Field(
        0.10, ge=0, le=MAX_STEER_M,
        description="Curvature regulation: slow down on arcs tighter than this, m.",
    )
    min_speed_mps: float = Field(
        0.01, ge=0, description="Floor of the regulated forward speed, m/s."
    )
    approach_dist_m: float = Field(
        0.08, ge=0, le=MAX_STEER_M,
        description="Slow down over this distance before the final waypoint, m.",
    )
    rotate_in_place_deg: float = Field(
        90.0, gt=0, le=180, description="Turn on the spot when the goal is further off, deg."
    )
    turn_wheel_speed_mps: float = Field(
        0.02, gt=0, description="Wheel speed when turning on the spot, m/s."
    )

    @model_validator(mode="after")
    def _lookahead(self) -> ControllerConfig:
        if self.lookahead_max_m < self.lookahead_min_m:
            raise CrossFieldError("lookahead_max_m", f"{self.lookahead_max_m} m must not be "
                                  f"below lookahead_min_m ({self.lookahead_min_m} m)")
        return self


class AvoidanceConfig(Section):
    """The interruptive stop-turn-go protocol."""

    enabled: bool = Field(True, description="React to detections at all.")
    stability_speed_mps: float = Field(
        0.04, gt=0,
        description="Above this speed an abrupt stop tumbles the ball: brake first (at "
        "most the motors' top speed, robot.max_wheel_speed_mps; there it never brakes), m/s.",
    )
    brake_decel_mps2: float = Field(
        0.15, gt=0, description="Deceleration used when braking from above the threshold, m/s²."
    )
    stopped_speed_mps: float = Field(
        0.002, gt=0, description="Speed under which the robot counts as stopped, m/s."
    )
    settle_s: float = Field(0.1, ge=0, description="Time to stand still before turning, s.")
    turn_deg: float = Field(90.0, gt=0, le=180, description="On-the-spot turn angle, deg.")
    turn_tolerance_deg: float = Field(3.0, gt=0, description="Turn counts as done within, deg.")
    detour_m: float = Field(
        0.12, gt=0, le=MAX_STEER_M,
        description="Distance to the intermediate waypoint (L1 in eq. 5), m.",
    )
    detour_timeout_s: float = Field(
        15.0, gt=0, description="Give up the intermediate waypoint after this long, s."
    )
    zero_alpha_turn: Literal["ccw", "cw"] = Field(
        "ccw", description="Turn direction for an obstacle dead ahead (α = 0), ccw or cw."
    )


class DrivetrainConfig(Section):
    """Wheel command shaping before the motors."""

    accel_mps2: float = Field(0.2, gt=0, description="Acceleration limit per wheel, m/s².")
    max_decel_mps2: float = Field(
        2.0, gt=0, description="Deceleration of an abrupt stop (motor limit), m/s²."
    )
    shell_speed_ratio: float = Field(
        1.0, gt=0, description="Ball (shell) speed over wheel surface speed (≈ 1), ratio."
    )
    keepalive_s: float = Field(
        0.05, ge=0, lt=0.2,
        description="An unchanged wheel command is re-sent only this often (it must beat "
        "the plant's 200 ms watchdog); a changed one goes out at once; 0: every tick, s.",
    )


class SafetyConfig(Section):
    """Maximum ages of inputs; an older input leads to a controlled stop."""

    # 0.25 s: 20 magnetometer periods, 7.5 mm of travel at cruise speed; tighter ages
    # tripped on scheduling stalls of ~100 ms seen on a loaded 2-core machine.
    sensor_max_age_s: float = Field(0.25, gt=0, le=2.0, description="Magnetometer sample, s.")
    pose_max_age_s: float = Field(0.25, gt=0, le=2.0, description="Pose, s.")
    wheels_max_age_s: float = Field(
        0.25, gt=0, le=2.0, description="Controller's wheel target, s."
    )
    target_max_age_s: float = Field(
        1.0, gt=0, le=MAX_AGE_S, description="Commander's target, s."
    )
    startup_grace_s: float = Field(
        2.0, ge=0, le=MAX_AGE_S,
        description="Time allowed for first inputs after start (an age like the others), s.",
    )
    recover_s: float = Field(
        1.0, ge=0,
        description="After a stale-input stop, inputs must be fresh this long to resume, s.",
    )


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


class VirgoConfig(Section):
    """The whole configuration."""

    robot_id: str = Field("r1", pattern=r"^[A-Za-z0-9_-]{1,32}$", description="Robot name.")
    robot: RobotConfig = RobotConfig()
    magnets: MagnetsConfig = MagnetsConfig()
    detector: DetectorConfig = DetectorConfig()
    rates: RatesConfig = RatesConfig()
    controller: ControllerConfig = ControllerConfig()
    avoidance: AvoidanceConfig = AvoidanceConfig()
    drivetrain: DrivetrainConfig = DrivetrainConfig()
    safety: SafetyConfig = SafetyConfig()
    sim: SimConfig = SimConfig()
    zenoh: ZenohConfig = ZenohConfig()
    commands: CommandsConfig = CommandsConfig()
    serial: SerialConfig = SerialConfig()

    @model_validator(mode="after")
    def _consistent(self) -> VirgoConfig:
        # Combinations no single section can check (each message names the key to fix).
        vmax = self.robot.max_wheel_speed_mps
        motors = f"the motors' {vmax:.4f} m/s (robot.motor_max_rpm, robot.wheel_diameter_m)"
        if self.controller.cruise_speed_mps > vmax:
            raise CrossFieldError(
                "controller.cruise_speed_mps",
                f"{self.controller.cruise_speed_mps} is above {motors}")
        if self.avoidance.stability_speed_mps > vmax:
            raise CrossFieldError(
                "avoidance.stability_speed_mps",
                f"{self.avoidance.stability_speed_mps} is above {motors}; at the motors' "
                "top speed the robot already never brakes")
        if self.avoidance.brake_decel_mps2 > self.drivetrain.max_decel_mps2:
            raise CrossFieldError(
                "avoidance.brake_decel_mps2",
                f"{self.avoidance.brake_decel_mps2} must not exceed drivetrain.max_decel_mps2 "
                f"({self.drivetrain.max_decel_mps2})")
        return self


# ---------------------------------------------------------------------------
# Loading


def describe_error(err: ValidationError) -> tuple[str, str | None]:
    """(message, dotted field) of the first error: one line, never the whole input.

    A `CrossFieldError` names its own key; any other input is shown only when it is a
    single value (a table or list is cut to 60 characters)."""
    first = err.errors()[0]
    loc = [str(p) for p in first["loc"]]
    more = len(err.errors()) - 1
    cause = first.get("ctx", {}).get("error")
    if isinstance(cause, CrossFieldError):
        loc.append(cause.field)
        msg = str(cause)
    else:
        msg = first["msg"]
        if "input" in first and first["type"] != "missing":
            got = repr(first["input"])
            msg += f"; got {got if len(got) <= 60 else got[:57] + '...'}"
    if more:
        msg += f" (and {more} more)"
    return msg, ".".join(loc) or None


def _describe(err: ValidationError, source: str) -> ConfigError:
    msg, field = describe_error(err)
    return ConfigError(msg, source=source, field=field)


def strict_json(data: Any, path: str = "") -> str:
    """`data` as JSON text for strict validation. TOML values JSON has no type for
    (dates, times) are refused here, naming the dotted key."""
    def check(v: Any, where: str) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                check(x, f"{where}.{k}" if where else str(k))
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                check(x, f"{where}.{i}" if where else str(i))
        elif v is not None and not isinstance(v, (bool, int, float, str)):
            raise ConfigError(f"a {type(v).__name__} is not a setting (give a number, "
                              "boolean, string or array)", field=where or None)

    check(data, path)
    return json.dumps(data, ensure_ascii=False)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into a ConfigError naming the file."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not a text file (TOML must be UTF-8; byte {exc.object[exc.start]:#04x}"
                          f" at offset {exc.start} is not)", source=str(p)) from exc
    except FileNotFoundError as exc:
        raise ConfigError("file not found", source=str(p)) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", source=str(p)) from exc
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc}", source=str(p)) from exc


def parse_override(text: str) -> tuple[list[str], Any]:
    """`section.key=value` → (["section", "key"], value). The value is read as TOML
    (so `true`, `1.5`, `[1, 2]`, `"text"`), falling back to a bare string."""
    if "=" not in text:
        raise ConfigError("expected section.key=value", source=f"--set {text}")
    key, raw = text.split("=", 1)
    path = [k.strip() for k in key.strip().split(".")]
    if not all(path):
        raise ConfigError("empty key", source=f"--set {text}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return path, value


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...]) -> None:
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for k in path[:-1]:
            child = node.setdefault(k, {})
            if not isinstance(child, dict):
                raise ConfigError(f"{k} is not a section", source=f"--set {text}")
            node = child
        node[path[-1]] = value


def merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def build_config(data: dict[str, Any], *, source: str = "config") -> VirgoConfig:
    """Validate `data` strictly (see the module doc); errors name `source` and the field."""
    try:
        text = strict_json(data)
    except ConfigError as exc:
        raise ConfigError(exc.message, source=source, field=exc.field) from exc
    try:
        cfg = VirgoConfig.model_validate_json(text, strict=True)
    except ValidationError as exc:
        raise _describe(exc, source) from exc
    # The catalogue imports this module, and the defaults above are built at import time,
    # so the magnet's name is checked here rather than in MagnetsConfig.
    from virgort.magnetics.catalog import CATALOG

    if cfg.magnets.magnet not in CATALOG:
        raise ConfigError(f"unknown magnet {cfg.magnets.magnet!r} (known: "
                          f"{', '.join(sorted(CATALOG))})", source=source, field="magnets.magnet")
    return cfg


def load_config(
    path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> VirgoConfig:
    """Defaults, then the file (if any), then the overrides; validated once at the end."""
    data: dict[str, Any] = read_toml(path) if path else {}
    source = str(path) if path else "defaults"
    try:
        build_config(data, source=source)
    except ConfigError:
        raise
    if overrides:
        apply_overrides(data, overrides)
        source += " + --set " + " ".join(overrides)
    return build_config(data, source=source)


def with_overrides(
    cfg: VirgoConfig, overrides: dict[str, Any] | list[str], *, source: str | None = None
) -> VirgoConfig:
    """A copy of `cfg` with overrides (a nested dict or a list of `section.key=value`),
    validated strictly like a file: `"0.04"` or `true` is not a number, `0` is not a
    boolean (`config.set` over Zenoh comes through here). `source` names them in errors."""
    data = cfg.model_dump(mode="json")
    if isinstance(overrides, dict):
        data = merge(data, overrides)
        source = source or "overrides"
    else:
        apply_overrides(data, overrides)
        source = source or "--set " + " ".join(overrides)
    return build_config(data, source=source)


# ---------------------------------------------------------------------------
# Writing: the documented TOML that `config/virgo.toml` is generated from


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(cfg: VirgoConfig, *, comments: bool = True) -> str:
    """The effective config as TOML, every key preceded by its documentation."""
    lines: list[str] = []
    if comments:
        lines += [
            "# virgort configuration. Generated by `virgort config show`;",
            "# every key is documented in virgort/config.py. Units are in the key names.",
            "",
        ]
    data = cfg.model_dump(mode="json")
    fields = type(cfg).model_fields
    for name, value in data.items():
        if isinstance(value, dict):
            continue
        if value is None:
            continue
        if comments and fields[name].description:
            lines.append(f"# {fields[name].description}")
        lines.append(f"{name} = {toml_value(value)}")
    for name, value in data.items():
        if not isinstance(value, dict):
            continue
        section = getattr(cfg, name)
        lines.append("")
        doc = type(section).__doc__
        if comments and doc:
            lines.append(f"# {doc.strip().splitlines()[0]}")
        lines.append(f"[{name}]")
        sub = type(section).model_fields
        for key, v in value.items():
            if v is None:
                if comments:
                    lines.append(f"# {sub[key].description}")
                    lines.append(f"# {key} = (unset)")
                continue
            if comments and sub[key].description:
                lines.append(f"# {sub[key].description}")
            lines.append(f"{key} = {toml_value(v)}")
    return "\n".join(lines) + "\n"
