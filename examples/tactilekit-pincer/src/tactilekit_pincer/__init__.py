"""A two-finger pincer with tactile pads: an example tactilekit gripper plugin."""
