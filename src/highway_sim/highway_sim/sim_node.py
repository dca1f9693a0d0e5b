"""highway_sim_node: the simulator core behind ROS 2 topics (a thin adapter).

Publishes  /vehicle/state, /lane/geometry, /sim/reward, /sim/trial_result, /sim/road
           (latched), /clock (when publish_clock)
Subscribes /vehicle/command
Serves     /sim/reset

Modes
  lockstep  publish the state of step k, wait for the command answering (trial, step k),
            then advance: deterministic and as fast as the controller allows. The state is
            re-sent every `resend_period` s while unanswered, so a late subscriber or a lost
            sample never stalls the loop. Terminal states are answered too (an ack) before
            the next trial starts, so a controller sees every trial end before the next begins.
  realtime  a timer at 1/dt advances with the latest valid command; with no command for
            `command_timeout` s the car coasts and steers straight, with a warning.
"""

from __future__ import annotations

import argparse
import math
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from highway_sim import ros_convert
from highway_sim.dynamics import DYNAMICS_NAMES
from highway_sim.schedule import TrialSchedule
from highway_sim.simulator import Simulator, sim_config_from_params
from highway_sim.track_library import TRACK_NAMES, resolve_track
from ibrl_msgs.msg import VehicleCommand
from ibrl_msgs.srv import ResetTrial

STATE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)

NODE_PARAMETERS = {
    # name: (default, description); the simulator core's parameters come from SimConfig
    "mode": ("lockstep", "lockstep | realtime"),
    "publish_clock": (True, "publish /clock with the simulation time"),
    "resend_period": (0.5, "[s] lockstep: re-send an unanswered state after this wall time"),
    "command_timeout": (0.5, "[s] realtime: coast and steer straight after this long unanswered"),
    "max_trials": (0, "stop stepping after this many trials (0 = run forever)"),
    "road_spacing": (2.0, "[m] sample spacing of the /sim/road polyline"),
    "schedule_tracks": ([""], "tracks cycled over trials ([''] = the 'track' parameter)"),
    "schedule_speeds": ([0.0], "[m/s] speeds cycled over trials ([0.0] = the 'speed' parameter)"),
    "schedule_order": ("cycle", "cycle | random (seeded by 'seed')"),
}


class HighwaySimNode(Node):
    def __init__(self, **kwargs):
        super().__init__("highway_sim_node", **kwargs)
        self._declare_parameters()
        self.mode = self.get_parameter("mode").value
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(
                f"parameter 'mode' must be 'lockstep' or 'realtime', got {self.mode!r}"
            )
        config = sim_config_from_params(self._core_params())
        self.schedule = self._schedule(config)
        self.sim = Simulator(config)
        self.max_trials = int(self.get_parameter("max_trials").value)
        self.trials_done = 0

        self.pub_state = self.create_publisher(
            ros_convert.VehicleState, "/vehicle/state", STATE_QOS
        )
        self.pub_lane = self.create_publisher(ros_convert.LaneGeometry, "/lane/geometry", STATE_QOS)
        self.pub_reward = self.create_publisher(ros_convert.Reward, "/sim/reward", STATE_QOS)
        self.pub_result = self.create_publisher(
            ros_convert.TrialResult, "/sim/trial_result", STATE_QOS
        )
        self.pub_road = self.create_publisher(ros_convert.Road, "/sim/road", LATCHED_QOS)
        self.pub_clock = None
        if self.get_parameter("publish_clock").value:
            self.pub_clock = self.create_publisher(ros_convert.Clock, "/clock", STATE_QOS)
        self.create_subscription(VehicleCommand, "/vehicle/command", self._on_command, STATE_QOS)
        self.create_service(ResetTrial, "/sim/reset", self._on_reset)

        self.sim_time = 0.0  # [s] simulation clock over all trials (stamps, /clock)
        self.command = (0.0, 0.0)  # latest valid command (realtime)
        self.last_command_wall = None
        self.awaiting_ack_of_terminal = False
        self.pending_reward = None  # reward of the step that led to the current state
        track, speed = self.schedule.trial(0)
        self.observation = self.sim.reset(track=track, speed=speed)
        self._publish_road()
        self._publish_observation()

        if self.mode == "lockstep":
            period = float(self.get_parameter("resend_period").value)
            self.create_timer(period, self._resend_unanswered)
            self.answered = False
        else:
            self.create_timer(self.sim.config.dt, self._realtime_tick)
        self.get_logger().info(
            f"{self.mode} on '{self.sim.config.track}', {self.sim.config.dynamics} dynamics, "
            f"{self.sim.config.speed:.1f} m/s, dt {self.sim.config.dt:.3f} s"
        )

    # ---- parameters ------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        for name, (default, description) in NODE_PARAMETERS.items():
            self.declare_parameter(name, default, ros_convert.descriptor(description))
        for name, (default, description) in ros_convert.core_parameter_defaults().items():
            self.declare_parameter(name, default, ros_convert.descriptor(description))

    def _core_params(self) -> dict:
        return {n: self.get_parameter(n).value for n in ros_convert.core_parameter_defaults()}

    def _schedule(self, config) -> TrialSchedule:
        tracks = [t for t in self.get_parameter("schedule_tracks").value if t] or [config.track]
        speeds = [v for v in self.get_parameter("schedule_speeds").value if v > 0] or [config.speed]
        order = self.get_parameter("schedule_order").value
        return TrialSchedule.of(tracks, speeds, order=order, seed=config.seed)

    # ---- publishing ------------------------------------------------------------------
    def _publish_road(self) -> None:
        spacing = float(self.get_parameter("road_spacing").value)
        self.pub_road.publish(ros_convert.road_msg(self.sim, spacing, self.sim_time))

    def _publish_observation(self) -> None:
        obs = self.observation
        self.pub_state.publish(ros_convert.state_msg(obs, self.sim_time))
        self.pub_lane.publish(ros_convert.lane_msg(obs, self.sim_time))
        if self.pending_reward is not None:
            reward, terminal, truncated = self.pending_reward
            self.pub_reward.publish(
                ros_convert.reward_msg(obs, reward, terminal, truncated, self.sim_time)
            )
        if self.pub_clock is not None:
            self.pub_clock.publish(ros_convert.clock_msg(self.sim_time))

    # ---- stepping --------------------------------------------------------------------
    def _advance(self, steering: float, acceleration: float) -> None:
        """One control step of the core, then publish what it produced."""
        if self.max_trials and self.trials_done >= self.max_trials:
            return
        result = self.sim.step(steering, acceleration)
        if result.clamped:
            self.get_logger().warning(
                f"command ({steering:.4g} rad, {acceleration:.4g} m/s²) clamped to the limits",
                throttle_duration_sec=5.0,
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
        if self.mode == "lockstep":
            self.awaiting_ack_of_terminal = True  # next trial starts when this state is answered
        else:
            self._start_next_trial()

    def _start_next_trial(self, **reset_args) -> None:
        self.awaiting_ack_of_terminal = False
        if self.max_trials and self.trials_done >= self.max_trials:
            self.get_logger().info(f"max_trials={self.max_trials} reached; idle")
            return
        track_before = self.sim.config.track
        if not reset_args:  # the schedule decides; a /sim/reset request decides itself
            track, speed = self.schedule.trial(self.sim.trial + 1)
            reset_args = {"track": track, "speed": speed}
        self.observation = self.sim.reset(**reset_args)
        self.pending_reward = None
        if self.sim.config.track != track_before:
            self._publish_road()
        self._publish_observation()
        if self.mode == "lockstep":
            self.answered = False

    # ---- callbacks -------------------------------------------------------------------
    def _on_command(self, msg: VehicleCommand) -> None:
        steering, acceleration = msg.steering_angle, msg.acceleration
        if not (math.isfinite(steering) and math.isfinite(acceleration)):
            self.get_logger().warning(
                f"rejected non-finite command (steering={steering}, acceleration={acceleration})",
                throttle_duration_sec=5.0,
            )
            return
        if self.mode == "realtime":
            self.command = (steering, acceleration)
            self.last_command_wall = self.get_clock().now()
            return
        obs = self.observation
        if msg.trial != obs.trial or msg.step != obs.step or self.answered:
            return  # an answer to an older state (or a duplicate): not for this step
        self.answered = True
        if self.awaiting_ack_of_terminal:
            self._start_next_trial()
            return
        self._advance(steering, acceleration)
        self.answered = False

    def _resend_unanswered(self) -> None:
        if not self.answered and not (self.max_trials and self.trials_done >= self.max_trials):
            self._publish_observation()

    def _realtime_tick(self) -> None:
        timeout = float(self.get_parameter("command_timeout").value)
        now = self.get_clock().now()
        fresh = (
            self.last_command_wall is not None
            and (now - self.last_command_wall).nanoseconds * 1e-9 <= timeout
        )
        if not fresh:
            self.get_logger().warning(
                f"no valid command for {timeout:.2f} s: coasting, steering straight",
                throttle_duration_sec=5.0,
            )
            self.command = (0.0, 0.0)
        self._advance(*self.command)

    def _on_reset(self, request: ResetTrial.Request, response: ResetTrial.Response):
        problem = validate_reset(request)
        if problem:
            response.success, response.message = False, problem
            response.trial = self.observation.trial
            return response
        if not self.awaiting_ack_of_terminal:
            summary = self.sim.end_trial("reset")
            if summary is not None:
                self.pub_result.publish(ros_convert.trial_result_msg(summary, self.sim_time))
        self._start_next_trial(
            track=request.track or None,
            speed=request.speed if request.speed > 0 else None,
            seed=request.seed if request.seed >= 0 else None,
            dynamics=request.dynamics or None,
        )
        response.success = True
        response.trial = self.observation.trial
        response.message = (
            f"trial {self.observation.trial} on '{self.sim.config.track}' at "
            f"{self.sim.config.speed:.1f} m/s, {self.sim.config.dynamics} dynamics"
        )
        return response


def validate_reset(request) -> str:
    """Why a reset request is refused, or '' when it is valid."""
    if request.track:
        try:
            resolve_track(request.track)
        except (ValueError, OSError) as exc:
            return f"{exc} (built-in tracks: {', '.join(TRACK_NAMES)})"
    if request.dynamics and request.dynamics not in DYNAMICS_NAMES:
        return f"unknown dynamics {request.dynamics!r}; valid: {', '.join(DYNAMICS_NAMES)}"
    if not math.isfinite(request.speed) or request.speed < 0:
        return f"speed must be a finite value >= 0 (0 keeps the current speed), got {request.speed}"
    return ""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(
        prog="highway_sim_node",
        description="Highway simulator node. Parameters: --ros-args --params-file "
        "config/highway_sim.yaml -p name:=value (see docs/simulator.md).",
    )
    parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    try:
        node = HighwaySimNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:  # bad parameter: say which, exit non-zero
        print(f"highway_sim_node: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
