# Planner diagnostics, published by planner_node every stats_period transitions.

std_msgs/Header header     # stamp = time of the last transition received
string strategy            # "none", "dyna", "forward", "backward" or "prioritized_sweeping"
uint64 transitions         # transitions received and used to update the model
uint64 rejected            # transitions dropped (wrong size or non-finite)
uint64 updates             # value-propagation updates done in total
uint32 updates_last_step   # updates done in the last planning slice
uint32 queue_length        # entries in the priority queue (prioritized sweeping), else 0
float64 model_error        # [1] running RMS one-step prediction error of the model, in scaled units
float64 budget_used        # [1] share of the per-step budget used in the last slice, in [0, 1]
