"""highway_sim."""
