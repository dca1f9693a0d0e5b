"""ibrl_controller."""
