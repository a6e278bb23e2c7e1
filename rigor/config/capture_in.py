"""Config sections of the bag front end: reading a ROS 2 bag (``bag``), stitching the two fisheyes into one
equirect (``stitch``) and IMU levelling (``level``). Defaults follow the reference pipeline (stage A and §2
of the reference notes); docs/bags.md describes them."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigor.config.base import Section


class BagConfig(Section):
    cam0_topic: str = Field("/cam0/image_raw/compressed", description="cam0 sensor_msgs/CompressedImage topic")
    cam1_topic: str = Field("/cam1/image_raw/compressed", description="cam1 sensor_msgs/CompressedImage topic")
    imu_topic: str = Field("/imu/data_raw", description="sensor_msgs/Imu topic")
    rate_hz: float = Field(3.0, gt=0, description="panorama rate: the cam0 frame nearest each target time")
    sync_tolerance_s: float = Field(0.005, gt=0, description="cam1 frame used only within this of the cam0 stamp")
    max_bad_fraction: float = Field(0.01, ge=0, le=1, description="the run fails when more selected frames are "
                                    "undecodable or unsynchronised")
    max_imu_gap_s: float = Field(0.5, gt=0, description="a longer gap between IMU samples fails the run")
    frames_per_chunk: int = Field(8, ge=1, description="panoramas per cached stitch unit")


class StitchConfig(Section):
    width_px: int | None = Field(None, ge=16, description="equirect width (even); None = max(1024, 2 x the "
                                 "narrower camera's width), the reference's size rule")
    fov_deg: float = Field(195.0, gt=90, lt=360, description="field of view of each fisheye; rays beyond half "
                           "of it from the optical axis are not taken from that camera")
    sphere_radius_m: float = Field(10.0, gt=0, description="virtual sphere that moves cam0 rays to cam1")
    levelling_remap: Literal["regions", "folded", "two_pass"] = Field(
        "regions", description="regions = folded, but each camera remapped only where the coarse grid says it "
        "is needed and blended only in the overlap and at field/mask edges (same pixels, faster); folded = one "
        "remap per camera straight into the levelled equirect over the whole equirect, its maps computed per "
        "frame on a coarse grid (coarse_step_deg) and upsampled; two_pass = stitch in the rig frame with maps "
        "built once, then rotate the equirect (exact maps, one more bilinear interpolation)")
    coarse_step_deg: float = Field(1.0, gt=0, description="regions and folded paths: spacing (deg of "
                                   "longitude) of the coarse grid its per-frame maps are computed on, "
                                   "floor(W deg / 360) pixels (8 at 2944 px wide; below 1 px: every pixel, exact "
                                   "maps)")


class LevelConfig(Section):
    method: Literal["velocity", "window", "smoother", "complementary", "none"] = Field(
        "velocity", description="velocity = offline smoother of attitude, velocity and IMU bias with a "
        "walking-speed prior (gtsam, the velocity_* and smoother_* fields; better on walks, worse than smoother "
        "at sharp corners with speed dips and in constant-rate turns: docs/bags.md); window = offline: the "
        "accelerometer averaged over a Gaussian window of window_sigma_s in the gyro-integrated frame "
        "(docs/bags.md); smoother = offline batch smoother of attitude and gyro bias (gtsam, the smoother_* "
        "fields); complementary = the reference's causal filter (tau_s, accel_gate_sigma); none = nominal "
        "rig frame only")
    window_sigma_s: float = Field(5.0, gt=0, description="standard deviation (s) of the Gaussian window of "
                                  "the window method (truncated at 3 sigma)")
    tau_s: float = Field(2.0, gt=0, description="time constant of the complementary filter (method complementary)")
    accel_gate_sigma: float = Field(0.2, gt=0, description="accelerometer weight exp(-((|a|-g0)/(sigma g0))^2/2)")
    use_timeshift: bool = Field(True, description="associate IMU samples at t_cam + timeshift_cam_imu "
                                "(the reference does not)")
    smoother_node_dt_s: float = Field(0.5, gt=0, description="methods smoother and velocity: spacing (s) of "
                                      "the nodes, each with a gravity-direction factor from the interval's "
                                      "mean specific force")
    smoother_bias_segment_s: float = Field(5.0, gt=0, description="methods smoother and velocity: the IMU bias "
                                           "is constant over segments of this length (s), linked by its random "
                                           "walk")
    smoother_accel_sigma_mps2: float = Field(0.05, gt=0, description="method smoother (and velocity's gravity "
                                             "factors): floor (m/s^2, a rig at rest) of a gravity-direction "
                                             "factor's sigma, which also grows with the interval's specific-force "
                                             "spread and |f| - g")
    smoother_turn_speed_mps: float = Field(8.0, ge=0, description="method smoother (and velocity's gravity "
                                           "factors): the factor's sigma also grows by this speed (m/s) times "
                                           "the interval's mean angular rate (a turn's centripetal acceleration)")
    smoother_initial_gyro_bias_sigma_radps: float = Field(0.01, gt=0, description="methods smoother and "
                                                          "velocity: prior sigma (rad/s) of the first segment's "
                                                          "gyro bias")
    smoother_gyro_walk_scale: float = Field(5.0, gt=0, description="method smoother: the calibration's "
                                            "gyroscope random walk is multiplied by this in the bias segments' "
                                            "links (1 = Kalibr's value: too stiff a bias on walks of minutes; "
                                            "bench/level_walks.py)")
    smoother_robust: Literal["cauchy", "huber", "none"] = Field("cauchy", description="method smoother (and "
                                                                "velocity's gravity factors): robust loss of the "
                                                                "gravity-direction factors")
    velocity_speed_sigma_mps: float = Field(0.4, gt=0, description="method velocity: spread (m/s) of a node's "
                                            "horizontal speed about the unknown walking speed (one per node, or "
                                            "one for the stream: velocity_speed_walk_mps)")
    velocity_speed_walk_mps: float = Field(0.14, ge=0, description="method velocity: the walking speed is one "
                                           "unknown per node, consecutive ones linked by a random walk of this "
                                           "density (m/s per sqrt(s)): a person's pace drifts over minutes "
                                           "(bench/level_walks.py); 0 = one speed for the whole stream")
    velocity_speed_turn_sigma_m: float = Field(0.5, ge=0, description="method velocity: the speed factor's "
                                               "sigma grows by this length (m) times the interval's mean turn "
                                               "rate (rad/s): people slow down in a turn")
    velocity_speed_robust: Literal["huber", "cauchy"] = Field("huber", description="method velocity: robust "
                                                              "loss of the walking-speed factors (stops, turns)")
    velocity_horizontal_sigma_mps: float = Field(10.0, gt=0, description="method velocity: sigma (m/s) of the "
                                                 "weak zero-mean prior on each node's horizontal velocity")
    velocity_vertical_sigma_mps: float = Field(3.0, gt=0, description="method velocity: sigma (m/s) of the "
                                               "zero-mean prior on each node's vertical velocity; weak, because "
                                               "the walking bob sampled at the nodes aliases into a slow wave")
    velocity_initial_accel_bias_sigma_mps2: float = Field(0.02, gt=0, description="method velocity: prior "
                                                          "sigma (m/s^2) of the first segment's accelerometer "
                                                          "bias")
    velocity_gravity_factors: bool = Field(True, description="method velocity: also the smoother's "
                                           "gravity-direction factors (a prior that an interval's mean "
                                           "acceleration is small: a smooth motion stays as precise as with "
                                           "the smoother)")
    velocity_position_noise_mps: float = Field(0.1, gt=0, description="method velocity: position integration "
                                               "noise density (m/s/sqrt(Hz)); positions are unused, kept loose "
                                               "(a tight one makes the system ill-conditioned)")
