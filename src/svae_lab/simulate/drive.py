"""One simulated run: the robot drives down a lane, situations happen, the scanner and encoders log.

    run = simulate_run(load_robot("terrasentia"), load_simulator("tiny"), run_index=0)

Each system step: maybe start a situation, let it (or normal driving) command the robot,
integrate the motion, then take one scan from the LiDAR's pose (the run log keeps one scan per
system step). Normal driving includes slow-downs, brief stops and drifts toward a row that recover,
so that speed or a tilted corridor alone does not give a situation away.
"""

from __future__ import annotations

import math

import numpy as np

from svae_lab.core.robot import SIMULATOR_EVENTS, RobotConfig
from svae_lab.data.runlog import RunLog
from svae_lab.simulate.anomalies import (
    Episode,
    RowCollision,
    Traversable,
    Untraversable,
    label_steps,
    plan_hold,
    row_penetration,
)
from svae_lab.simulate.field import Field, Primitives
from svae_lab.simulate.motion import Command, Robot
from svae_lab.simulate.obstacles import lodged_plant, small_obstacle, weed_mass
from svae_lab.simulate.raycast import BeamGeometry, cast_scan
from svae_lab.simulate.simulator_config import ANOMALIES, SimulatorConfig

PUSH_AHEAD_M = 0.25  # leaves this far ahead of the robot's front are already bent aside


def _start_episode(
    event: str, sim: SimulatorConfig, robot: Robot, spacing: float, rng: np.random.Generator
) -> Episode:
    ev, motion, body = sim.events, sim.motion, robot.robot.body
    rate = robot.robot.system_rate_hz
    hold = plan_hold(ev, rng, rate)
    load = rng.uniform(*motion.blocked_load)
    give_up = int(round(rng.uniform(*ev.give_up_s) * rate))
    stop_after = give_up if rng.random() < ev.give_up_prob else None
    if event == "row_collision":
        return RowCollision(
            event,
            hold,
            side=1 if rng.random() < 0.5 else -1,
            drift_heading=math.radians(rng.uniform(*ev.drift_heading_deg)),
            push_depth=rng.uniform(*motion.push_depth_m),
            load=load,
            stop_after=stop_after,
            rng=np.random.default_rng(rng.integers(2**63)),
        )
    lidar_x, _ = robot.lidar_xy
    x = lidar_x + rng.uniform(*ev.obstacle_distance_m)
    if event == "untraversable_obstacle":
        if rng.random() < 0.55:
            width = min(rng.uniform(1.4, 2.2) * body.width_m, 0.95 * spacing)
            obstacle = weed_mass(rng, x, width)
        else:
            obstacle = lodged_plant(rng, x, spacing)
        points = np.concatenate([obstacle.circles[:, 0], obstacle.segments[:, [0, 2]].ravel()])
        return Untraversable(
            event,
            hold,
            obstacle=obstacle,
            face_x=float(points.min()) if points.size else x,
            stop_gap=rng.uniform(*ev.stop_gap_m),
            stop_after=stop_after,
            push_depth=rng.uniform(*motion.push_depth_m),
            load=load,
            dodge=(1 if rng.random() < 0.5 else -1) * rng.uniform(*ev.obstacle_dodge_m),
        )
    track = 0.5 * body.width_m * (1 if rng.random() < 0.5 else -1)
    lateral = float(rng.choice([0.0, track])) + rng.normal(0, 0.03)
    return Traversable(
        event,
        hold,
        obstacle=small_obstacle(rng, x, lateral, ev.traversable_visible_prob),
        obstacle_x=x,
        lateral=lateral,
        stop_steps=max(1, int(round(rng.uniform(*ev.traversable_stop_s) * rate))),
        stop_speed=rng.uniform(*ev.traversable_stop_speed_mps),
        climb_speed=rng.uniform(*ev.traversable_climb_speed_mps),
        drag=rng.uniform(0.3, 0.8),
    )


def simulate_run(robot_cfg: RobotConfig, sim: SimulatorConfig, run_index: int) -> RunLog:
    """Simulate run number `run_index` of the benchmark (seeded by the config's seed and it)."""
    rng = np.random.default_rng([sim.seed, run_index])
    rate, ev = robot_cfg.system_rate_hz, sim.events
    n_steps = int(rng.integers(sim.run_steps[0], sim.run_steps[1] + 1))
    spacing = max(
        robot_cfg.body.width_m + 0.2,
        rng.normal(sim.field.row_spacing_m, sim.field.row_spacing_std_m),
    )
    field = Field(sim.field, spacing, rng)
    robot = Robot(robot_cfg, sim.motion, rng)
    beams = BeamGeometry.for_robot(robot_cfg)
    body, cruise_mean = robot_cfg.body, robot_cfg.body.cruise_speed_mps
    weights = np.array([ev.weights.get(event, 0.0) for event in ANOMALIES])
    p_anomaly, p_slow, p_wobble = (
        x / 60.0 / rate
        for x in (ev.anomalies_per_minute, ev.slowdowns_per_minute, ev.wobbles_per_minute)
    )
    # The box the body sweeps, in the sensor frame: what is in it is pushed aside.
    behind = 0.5 * body.length_m + body.lidar_offset_m
    front = 0.5 * body.length_m - body.lidar_offset_m
    half_width = 0.5 * body.width_m + 0.02

    ranges = np.empty((n_steps, beams.n_beams), dtype=np.float32)
    speeds = np.empty((n_steps, 2), dtype=np.float32)
    reset = np.zeros(n_steps, dtype=bool)
    spans: list[tuple[int, int, int]] = []
    episode: Episode | None = None
    settle = int(ev.settle_s * rate)
    slow_left, slow_speed, wobble_left, wobble_offset = 0, 0.0, 0, 0.0
    cruise = cruise_mean
    for step in range(n_steps):
        if episode is not None and episode.done:
            if episode.onset is not None:
                class_index = robot_cfg.class_index(robot_cfg.event_classes[episode.event])
                spans.append((episode.onset, step - 1, class_index))
            if episode.reset_after:
                jump = rng.uniform(*ev.reset_jump_m)
                robot.place(robot.x + jump + 1.0, rng.normal(0, 0.03), rng.normal(0, 0.03))
                reset[step] = True
            episode, settle = None, int(ev.settle_s * rate)
        settle -= 1
        if episode is None:
            if row_penetration(robot, spacing)[0] > 0:  # drifted into a row on its own
                episode = _start_episode("row_collision", sim, robot, spacing, rng)
            elif settle <= 0 and rng.random() < p_anomaly:
                event = ANOMALIES[rng.choice(len(ANOMALIES), p=weights / weights.sum())]
                episode = _start_episode(event, sim, robot, spacing, rng)
        if slow_left <= 0 and rng.random() < p_slow:
            slow_left = int(rng.uniform(*ev.slowdown_s) * rate)
            slow_speed = rng.uniform(*ev.slowdown_speed_mps)
        if wobble_left <= 0 and rng.random() < p_wobble:
            wobble_left = int(rng.uniform(2.0, 6.0) * rate)
            wobble_offset = rng.choice([-1, 1]) * rng.uniform(0.04, 0.12)
        if rng.random() < 0.05:  # the navigation's speed set-point varies a little
            cruise = cruise_mean * rng.uniform(0.8, 1.1)
        if episode is not None:
            command = episode.command(step, robot, spacing, cruise)
        else:
            command = Command(
                speed=slow_speed if slow_left > 0 else cruise,
                centre_offset=wobble_offset if wobble_left > 0 else 0.0,
            )
        slow_left, wobble_left = slow_left - 1, wobble_left - 1
        speeds[step] = robot.step(command)

        lidar_x, lidar_y = robot.lidar_xy
        # Leaves ahead are bent aside by a moving body, not by one the plants hold back.
        canopy = (
            field.near(lidar_x, sim.field.view_radius_m)
            .to_sensor(lidar_x, lidar_y, robot.heading)
            .outside_box(-behind, front + PUSH_AHEAD_M * (1.0 - command.blocked), half_width)
        )
        parts = [canopy]
        if episode is not None:
            obstacle = episode.obstacle.to_sensor(lidar_x, lidar_y, robot.heading)
            parts.append(obstacle.outside_box(-behind, front, half_width))
        local = Primitives.concat(parts)
        ranges[step] = _sense(local, beams, robot_cfg, rng, sim.field.view_radius_m)
    if episode is not None and episode.onset is not None:
        class_index = robot_cfg.class_index(robot_cfg.event_classes[episode.event])
        spans.append((episode.onset, n_steps - 1, class_index))
    assert SIMULATOR_EVENTS[0] == "normal"
    return RunLog(
        run_id=f"run_{run_index:04d}",
        t=np.arange(n_steps, dtype=np.float64) / rate,
        ranges=ranges,
        v_left=speeds[:, 0].copy(),
        v_right=speeds[:, 1].copy(),
        label=label_steps(n_steps, spans, ev.label_jitter_steps, rng),
        reset=reset,
    )


def _sense(
    local: Primitives,
    beams: BeamGeometry,
    robot: RobotConfig,
    rng: np.random.Generator,
    view_radius: float,
) -> np.ndarray:
    """One scan with the scanner's range noise and dropouts (beams that return nothing)."""
    scan = cast_scan(
        local.circles, local.segments, beams, min(robot.lidar.range_max_m, view_radius)
    )
    scan = scan + rng.normal(0.0, robot.lidar.range_noise_m, scan.shape)
    scan[rng.random(scan.shape) < robot.lidar.dropout_prob] = np.inf
    return np.maximum(scan, 0.0).astype(np.float32)
