def main(argv=None):
    print("highway_sim_node: placeholder")
