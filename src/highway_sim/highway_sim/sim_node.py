"""highway_sim_node: the simulator core behind ROS 2 topics (a thin adapter).

Publishes  /vehicle/state, /lane/geometry, /sim/reward, /sim/trial_result, /sim/road
           (latched), /clock (when publish_clock); with a traffic scenario (parameter
           `scenario`, docs/traffic.md) also /sim/tracking and /sim/traffic every step
Subscribes /vehicle/command
Serves     /sim/reset

Modes
  lockstep  publish the state of step k, wait for the command answering (trial, step k),
            then advance: deterministic and as fast as the controller allows. A state left
            unanswered for `resend_period` s is re-sent, so a late subscriber or a lost
            sample never stalls the loop. Terminal states are answered too (an ack) before
            the next trial starts, so a controller sees every trial end before the next begins.
  realtime  a timer at 1/dt (wall clock) advances with the latest valid command; with no valid
            command for `command_timeout` s the car coasts and steers straight, with a
            warning, until commands return.

Bad input never reaches the dynamics: a non-finite command is dropped (throttled warning),
an out-of-range one is clamped to the limits by the core (throttled warning), a reset naming
an unknown track or dynamics is refused with the valid names, and a bad parameter stops the
node at start with a message naming it (exit status 2).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node

from highway_sim import ros_convert
from highway_sim.dynamics import DYNAMICS_NAMES
from highway_sim.ros import (
    LATCHED_QOS,
    STATE_QOS,
    declare_dataclass,
    node_main,
    read_dataclass,
    refuse_unknown_parameters,
)
from highway_sim.schedule import TrialSchedule
from highway_sim.simulator import SimConfig, Simulator, sim_config_from_params
from highway_sim.track_library import TRACK_NAMES
from highway_sim.validation import param, validate
from ibrl_msgs.msg import VehicleCommand
from ibrl_msgs.srv import ResetTrial

WARN_THROTTLE = 5.0  # [s] between repeats of one bad-input warning


@dataclass(frozen=True)
class NodeOptions:
    """The node's own parameters (the core's come from SimConfig); validated at start."""

    mode: str = param("lockstep", "lockstep | realtime", choices=("lockstep", "realtime"))
    publish_clock: bool = param(True, "publish /clock with the simulation time")
    resend_period: float = param(0.5, "[s] lockstep: re-send a state unanswered this long", gt=0.0)
    command_timeout: float = param(
        0.5, "[s] realtime: coast, steer straight after this long", gt=0.0
    )
    max_trials: int = param(0, "stop stepping after this many trials (0 = run forever)", ge=0)
    road_spacing: float = param(2.0, "[m] sample spacing of the /sim/road polyline", gt=0.0)
    schedule_tracks: tuple[str, ...] = param(
        ("",), "tracks cycled over trials ([''] = parameter 'track')"
    )
    schedule_speeds: tuple[float, ...] = param(
        (0.0,), "[m/s] speeds cycled ([0.0] = parameter 'speed')", ge=0.0
    )
    schedule_order: str = param(
        "cycle", "cycle | random (seeded by 'seed')", choices=("cycle", "random")
    )

    def __post_init__(self) -> None:
        validate(self, "parameter {name!r} must be {rule}, got {value!r}")

    def schedule(self, track: str, speed: float, seed: int) -> TrialSchedule:
        tracks = [t for t in self.schedule_tracks if t] or [track]
        speeds = [float(v) for v in self.schedule_speeds if v > 0] or [speed]
        try:
            return TrialSchedule.of(tracks, speeds, order=self.schedule_order, seed=seed)
        except ValueError as exc:
            name = "schedule_tracks" if any(self.schedule_tracks) else "track"
            raise ValueError(f"parameter {name!r}: {exc}") from None


class HighwaySimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("highway_sim_node", **kwargs)
        # dynamically typed: NodeOptions and SimConfig check the types (so `speed:=30` works
        # and `speed:=abc` names the parameter)
        declare_dataclass(self, NodeOptions, dynamic_typing=True)
        declare_dataclass(self, SimConfig, dynamic_typing=True)
        refuse_unknown_parameters(self, "docs/simulator.md")
        self.options = NodeOptions(**read_dataclass(self, NodeOptions))
        config = sim_config_from_params(read_dataclass(self, SimConfig))
        if config.scenario:  # its track / speed / trial length (the core applies it too)
            from highway_sim.traffic.scenario import apply_scenario, load_scenario

            config = apply_scenario(config, load_scenario(config.scenario))
        self.schedule = self.options.schedule(config.track, config.speed, config.seed)
        self.mode = self.options.mode
        self.max_trials = self.options.max_trials
        track, speed = self.schedule.trial(0)
        self.sim = Simulator(config.replace(track=track, speed=speed))
        self.trials_done = 0  # trials ended by off_road or timeout (what max_trials counts)

        self.pub_state = self.create_publisher(
            ros_convert.VehicleState, "/vehicle/state", STATE_QOS
        )
        self.pub_lane = self.create_publisher(ros_convert.LaneGeometry, "/lane/geometry", STATE_QOS)
        self.pub_reward = self.create_publisher(ros_convert.Reward, "/sim/reward", STATE_QOS)
        self.pub_result = self.create_publisher(
            ros_convert.TrialResult, "/sim/trial_result", STATE_QOS
        )
        self.pub_road = self.create_publisher(ros_convert.Road, "/sim/road", LATCHED_QOS)
        self.pub_tracking = self.pub_traffic = None  # traffic scenarios only
        if config.scenario:
            self.pub_tracking = self.create_publisher(
                ros_convert.Tracking, "/sim/tracking", STATE_QOS
            )
            self.pub_traffic = self.create_publisher(ros_convert.Traffic, "/sim/traffic", STATE_QOS)
        self.pub_clock = None
        if self.options.publish_clock:
            self.pub_clock = self.create_publisher(ros_convert.Clock, "/clock", STATE_QOS)
        self.create_subscription(VehicleCommand, "/vehicle/command", self._on_command, STATE_QOS)
        self.create_service(ResetTrial, "/sim/reset", self._on_reset)

        self.sim_time = 0.0  # [s] simulation clock over all trials (stamps, /clock)
        self.command = (0.0, 0.0)  # realtime: latest valid command (coast until one comes)
        self.last_command_wall = time.monotonic()  # realtime: when it came (the timeout's start)
        self.coasting = False  # realtime: in a command timeout
        self.awaiting_ack_of_terminal = False
        self.answered = False  # lockstep: the current state's command has arrived
        self.published_wall = 0.0  # monotonic time the current state was (re)published
        self.pending_reward = None  # reward of the step that led to the current state
        self.observation = self.sim.reset()
        self._publish_road()
        self._publish_observation()

        # Timers run on the steady clock: wall rate even under use_sim_time (/clock is ours).
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        if self.mode == "lockstep":
            self.create_timer(self.options.resend_period / 2, self._resend_unanswered, clock=steady)
        else:
            self.create_timer(self.sim.config.dt, self._realtime_tick, clock=steady)
        self.get_logger().info(
            f"{self.mode} on '{self.sim.config.track}', {self.sim.config.dynamics} dynamics, "
            f"{self.sim.config.speed:.1f} m/s, dt {self.sim.config.dt:.3f} s"
        )

    @property
    def idle(self) -> bool:
        """max_trials trials have ended: nothing more is stepped."""
        return bool(self.max_trials) and self.trials_done >= self.max_trials

    # ---- publishing ------------------------------------------------------------------
    def _publish_road(self) -> None:
        self.pub_road.publish(
            ros_convert.road_msg(self.sim, self.options.road_spacing, self.sim_time)
        )

    def _publish_observation(self) -> None:
        obs, t = self.observation, self.sim_time
        self.pub_state.publish(ros_convert.state_msg(obs, t))
        self.pub_lane.publish(ros_convert.lane_msg(obs, t))
        if self.pub_tracking is not None:
            self.pub_tracking.publish(ros_convert.tracking_msg(obs, t))
            self.pub_traffic.publish(ros_convert.traffic_msg(self.sim, t))
        if self.pending_reward is not None:
            reward, terminal, truncated = self.pending_reward
            self.pub_reward.publish(ros_convert.reward_msg(obs, reward, terminal, truncated, t))
        if self.pub_clock is not None:
            self.pub_clock.publish(ros_convert.clock_msg(t))
        self.published_wall = time.monotonic()

    # ---- stepping --------------------------------------------------------------------
    def _advance(self, steering: float, acceleration: float) -> None:
        """One control step of the core, then publish what it produced."""
        result = self.sim.step(steering, acceleration)
        if result.clamped:
            cfg = self.sim.config
            self.get_logger().warning(
                f"command (steering {steering:.4g} rad, acceleration {acceleration:.4g} m/s²) "
                f"clamped to |steering| <= {cfg.max_steering:g}, "
                f"{cfg.min_acceleration:g} <= acceleration <= {cfg.max_acceleration:g}",
                throttle_duration_sec=WARN_THROTTLE,
            )
        self.sim_time += self.sim.config.dt
        self.observation = result.observation
        truncated = result.summary is not None and result.summary.termination_reason == "timeout"
        self.pending_reward = (result.reward, result.terminal, truncated)
        self._publish_observation()
        if result.summary is not None:
            self._finish_trial(result.summary)

    def _finish_trial(self, summary) -> None:
        self.pub_result.publish(ros_convert.trial_result_msg(summary, self.sim_time))
        self.trials_done += 1
        self.get_logger().info(
            f"trial {summary.trial} {summary.termination_reason}: "
            f"reward {summary.total_reward:.3f}, {summary.duration:.1f} s, "
            f"RMS lateral {summary.rms_lateral_error:.3f} m"
        )
        if self.idle:
            self.get_logger().info(f"max_trials={self.max_trials} reached; idle")
        elif self.mode == "lockstep":
            self.awaiting_ack_of_terminal = True  # next trial starts when this state is answered
        else:
            self._start_next_trial()

    def _start_next_trial(self, **reset_args) -> None:
        """Reset the core (the schedule's next trial, or `reset_args` from /sim/reset) and
        publish the new trial's first state. Raises ValueError for bad reset_args, before
        anything changes."""
        track_before = self.sim.config.track
        if not reset_args:  # the schedule decides; a /sim/reset request decides itself
            track, speed = self.schedule.trial(self.sim.trial + 1)
            reset_args = {"track": track, "speed": speed}
        was_active = self.sim.active
        self.observation = self.sim.reset(**reset_args)
        if was_active:  # a /sim/reset interrupted a running trial
            self.pub_result.publish(
                ros_convert.trial_result_msg(self.sim.last_summary, self.sim_time)
            )
        self.awaiting_ack_of_terminal = False
        self.pending_reward = None
        self.sim_time += self.sim.config.dt  # a tick per trial boundary: unique state stamps
        if self.sim.config.track != track_before:
            self._publish_road()
        self.answered = False
        self._publish_observation()

    # ---- callbacks -------------------------------------------------------------------
    def _on_command(self, msg: VehicleCommand) -> None:
        steering, acceleration = msg.steering_angle, msg.acceleration
        if not (math.isfinite(steering) and math.isfinite(acceleration)):
            self.get_logger().warning(
                f"rejected non-finite command (steering={steering}, acceleration={acceleration})"
                f" for trial {msg.trial} step {msg.step}",
                throttle_duration_sec=WARN_THROTTLE,
            )
            return
        if self.mode == "realtime":
            self.command = (steering, acceleration)
            self.last_command_wall = time.monotonic()
            return
        obs = self.observation
        if self.answered or self.idle or msg.trial != obs.trial or msg.step != obs.step:
            return  # an answer to an older state, a duplicate, or nothing left to run
        self.answered = True
        if self.awaiting_ack_of_terminal:
            self._start_next_trial()
        else:
            self._advance(steering, acceleration)
            self.answered = False

    def _resend_unanswered(self) -> None:
        waited = time.monotonic() - self.published_wall
        if not self.answered and not self.idle and waited >= self.options.resend_period:
            self._publish_observation()

    def _realtime_tick(self) -> None:
        if self.idle:
            return
        timeout = self.options.command_timeout
        if time.monotonic() - self.last_command_wall > timeout:
            if not self.coasting:
                self.coasting = True
                self.get_logger().warning(
                    f"no valid command for {timeout:.2f} s: coasting, steering straight"
                )
            self.command = (0.0, 0.0)
        elif self.coasting:
            self.coasting = False
            self.get_logger().info("commands are back: following them again")
        self._advance(*self.command)

    def _on_reset(self, request: ResetTrial.Request, response: ResetTrial.Response):
        response.trial = self.observation.trial
        problem = validate_reset(request)
        if not problem and self.idle:
            problem = f"max_trials={self.max_trials} trials are done; the simulator is idle"
        if not problem:
            try:
                self._start_next_trial(
                    track=request.track or None,
                    speed=request.speed if request.speed > 0 else None,
                    seed=request.seed if request.seed >= 0 else None,
                    dynamics=request.dynamics or None,
                )
            except (ValueError, OSError) as exc:  # e.g. a malformed track file
                problem = str(exc)
        if problem:
            self.get_logger().warning(f"/sim/reset refused: {problem}")
            response.success, response.message = False, problem
            return response
        cfg = self.sim.config
        response.success = True
        response.trial = self.observation.trial
        response.message = (
            f"trial {self.observation.trial} on '{cfg.track}' at {cfg.speed:.1f} m/s, "
            f"{cfg.dynamics} dynamics"
        )
        return response


def validate_reset(request) -> str:
    """Why a reset request is refused, or '' when it is valid (names are checked here; a
    track file is loaded, and checked, by the reset itself)."""
    track = request.track
    if track and not track.endswith((".yaml", ".yml")) and track not in TRACK_NAMES:
        return f"unknown track {track!r}; valid: {', '.join(TRACK_NAMES)} or a track .yaml path"
    if request.dynamics and request.dynamics not in DYNAMICS_NAMES:
        return f"unknown dynamics {request.dynamics!r}; valid: {', '.join(DYNAMICS_NAMES)}"
    if not math.isfinite(request.speed) or request.speed < 0:
        return f"speed must be a finite value >= 0 (0 keeps the current speed), got {request.speed}"
    return ""


def main(argv: list[str] | None = None) -> int:
    return node_main(
        "highway_sim_node",
        "Highway simulator node. Parameters: --ros-args --params-file "
        "config/highway_sim.yaml -p name:=value (see docs/simulator.md, 'The node').",
        lambda _args, context: HighwaySimNode(context=context),
        argv,
    )


if __name__ == "__main__":
    sys.exit(main())
