"""The world model: the tree of affixed nodes, devices and sensing (numpy only)."""
