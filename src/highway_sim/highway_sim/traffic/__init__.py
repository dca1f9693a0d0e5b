"""Traffic for the vehicle-tracking task (docs/traffic.md): the Intelligent Driver Model,
the lead vehicle's speed profile, scenario files, the multi-lane world and the tracking task.

Opt-in: the simulator only creates traffic when SimConfig.scenario names a scenario; with
scenario '' (the default) it is the lane-following simulator of Section 3, unchanged.
"""
