"""The exploration loop: where to touch next, how to get there, when to stop.

``candidates`` scores palm poses by information gain, ``convergence`` decides when the
belief has stopped changing, ``episode`` runs the loop on a :class:`~tactilekit.interfaces.Robot`
and ``run`` builds one episode from plugin names and writes its files.
"""
