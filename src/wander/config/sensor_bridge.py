"""Configuration of the sensor bridge and of its mock driver (the simulated
person and FT sensor)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from wander.config.section import Section, fitted



class PersonConfig(Section):
    mass_kg: float = Field(70.0, ge=30.0, le=200.0)
    height_m: float = Field(1.72, ge=1.2, le=2.2)
    path: str = Field("demo", description="a built-in path name or a path JSON file")
    loop: bool | None = Field(None, description="repeat the path; None keeps the path file's choice")
    # The lumbar support: a stiff spring-damper between pelvis and sensor.
    coupling_stiffness_n_per_m: float = Field(2500.0, gt=0.0, le=50_000.0)
    coupling_damping_ns_per_m: float = Field(250.0, ge=0.0, le=5_000.0)
    coupling_stiffness_nm_per_rad: float = Field(150.0, gt=0.0, le=5_000.0)
    coupling_damping_nms_per_rad: float = Field(15.0, ge=0.0, le=500.0)
    # What a person plausibly exerts at the pelvis.
    max_force_n: float = Field(250.0, gt=0.0, le=1000.0)
    max_torque_nm: float = Field(40.0, gt=0.0, le=200.0)
    body_weight_support: float = Field(0.2, ge=0.0, le=0.8, description="fraction of weight carried by the robot")
    # A person pushing on a robot that holds still (a safety stop) does not
    # push on for ever: they give way and stand until it may move again.
    gives_way_after_s: float = Field(1.0, ge=0.0, le=60.0,
                                     description="pushing on a robot that does not move for this long, the person "
                                                 "gives way and stands (0: pushes on for ever)")
    stands_s: float = Field(3.0, ge=0.0, le=60.0, description="then stands this long before walking on")
    # The pelvis does not glide: walking, it swings fore-aft once a step and
    # sideways once a stride. The interface's straps and soft tissue pass a
    # fraction of the pelvis's centimetres to the rigid frame. The live
    # stack's person and the study's are the same (issue 31): these defaults
    # are what ``wander study --calibrate`` fitted or left (docs/study/calibration.md).
    gait_fore_aft_m: float = Field(0.001, ge=0.0, le=0.05,
                                   description="fore-aft pelvis oscillation amplitude at the step frequency, "
                                               "at full walking speed")
    gait_lateral_m: float = Field(0.002, ge=0.0, le=0.08,
                                  description="lateral pelvis sway amplitude at the stride frequency (half the step "
                                              "frequency), at full walking speed")
    gait_step_hz: float = Field(1.8, gt=0.5, le=3.0, description="steps per second")
    gait_speed_m_s: float = Field(0.6, gt=0.05, le=2.0,
                                  description="walking speed at which the oscillation has its full amplitude "
                                              "(below it, proportionally less; standing, none)")
    # What the gait's muscles push on the interface besides carrying the
    # pelvis along the path: a force the person spends whatever the robot's
    # parameters, fore-aft at the step frequency and sideways at the stride
    # frequency, scaled with the walking speed like the oscillation above.
    sway_force_n: float = Field(
        0.0, ge=0.0, le=100.0, description="lateral force amplitude at the stride frequency, at full walking speed",
        json_schema_extra=fitted(0.0, 30.0, "the gait's lateral push on a pelvis-attached interface: up to tens of "
                                            "newtons (our statement, not a measurement)"))
    step_force_n: float = Field(
        0.0, ge=0.0, le=100.0, description="fore-aft force amplitude at the step frequency, at full walking speed",
        json_schema_extra=fitted(0.0, 20.0, "the same fore-aft, smaller than sideways (our statement)"))
    comfortable_push_n: float = Field(
        22.0, ge=0.0, le=200.0,
        description="the person walks slower against a robot that takes more than this steady push (N, over the "
                    "last second) to move, keeping the push near it, and back up to the path's pace below it; 0: "
                    "the path's pace whatever the push",
        json_schema_extra=fitted(14.0, 38.0, "a walker's steady push on a walking aid: tens of newtons; a resisted "
                                             "walker slows (our statement, not a measurement)"))
    lateral_push_ratio: float = Field(
        0.4, ge=0.2, le=1.0,
        description="the comfortable push sideways, as a fraction of the comfortable push ahead "
                    "(comfortable_push_n): a sideways push counts that much more",
        json_schema_extra=fitted(0.4, 1.0, "side-stepping is slower and weaker than walking ahead: the same push "
                                           "sideways is the harder one (our statement, not a measurement)"))
    roll_out: float = Field(
        2.0 / 3.0, ge=0.0, le=1.0,
        description="into a stop, how far the person lets the support roll on its own damping instead of braking "
                    "it along the path's ramp (0: brakes along the ramp; 1: goes with the support from where it "
                    "would roll to the stop), judged by the support's felt time constant M / C",
        json_schema_extra=fitted(0.0, 1.0, "people plan with an internal model of what they move (Flanagan and "
                                           "Wing 1997; Dingwell, Mah and Mussa-Ivaldi 2002): from not at all to "
                                           "fully"))
    trial_variability: float = Field(0.1, ge=0.0, le=0.5,  # stated, not fitted
                                     description="the person's own variability between trials: the coefficient of "
                                                 "variation of the gait's amplitude (a quarter of it for the step "
                                                 "frequency), drawn once per walk from its seed")
    seed: int = 0


class SensorModelConfig(Section):
    # Section II-A: resolution about 0.3 N perpendicular to the torso (x),
    # 0.4 N on the other axes; range 4000 N and 1800 N.
    noise_n: tuple[float, float, float] = (0.15, 0.2, 0.2)
    noise_nm: tuple[float, float, float] = (0.01, 0.01, 0.01)
    bias_n: tuple[float, float, float] = (2.5, -1.5, 4.0)
    bias_nm: tuple[float, float, float] = (0.1, -0.05, 0.05)
    range_n: tuple[float, float, float] = (4000.0, 1800.0, 1800.0)
    range_nm: tuple[float, float, float] = (150.0, 150.0, 150.0)
    filter_hz: float | None = Field(None, gt=0.0, le=1000.0,
                                    description="the sensor's own low-pass (first order) as configured on the "
                                                "device; None: unfiltered")


class NetFTConfig(Section):
    """An ATI Net F/T over UDP (RDT). The calibration comes from the sensor's
    netftapi2.xml (``config_url``, or a saved ``config_file``), or is given."""

    host: str = "192.168.1.1"
    port: int = Field(49152, ge=1, le=65535)
    config_url: str | None = Field(None, description="e.g. http://192.168.1.1/netftapi2.xml")
    config_file: str | None = None
    counts_per_force: float | None = Field(None, gt=0.0)
    counts_per_torque: float | None = Field(None, gt=0.0)
    force_unit: str = "N"
    torque_unit: str = "Nmm"
    decimation: int = Field(1, ge=1, le=100, description="publish the mean of this many records")
    restart_ms: float = Field(100.0, ge=10.0, le=5000.0, description="re-send start after this much silence")
    bias_on_start: bool = Field(False, description="send the device's bias command before streaming")


class SensorBridgeConfig(Section):
    driver: Literal["mock", "netft"] = Field("mock", description="mock: the simulated person; netft: an ATI Net F/T")
    netft: NetFTConfig = Field(default_factory=NetFTConfig)
    rate_hz: float = Field(1000.0, ge=10.0, le=10_000.0)
    frame: str = "ft_sensor"
    person: PersonConfig = Field(default_factory=PersonConfig)
    sensor: SensorModelConfig = Field(default_factory=SensorModelConfig)
    odom_timeout_ms: float = Field(200.0, ge=10.0, le=5000.0, description="older odometry is not extrapolated")
    wait_for_subscriber: bool = Field(True, description="start streaming once the controller listens")
    max_samples: int | None = Field(None, ge=1, description="stop streaming after this many (benchmarks)")
