"""Built-in tactilekit plugins."""
