"""Package discovery that follows the plugins/ -> tactilekit_plugins mapping.

pyproject.toml holds all metadata; this file only lists the packages, so a new
subpackage under tactilekit/ or plugins/ ships without editing a list.
"""

from setuptools import find_packages, setup

core = find_packages(include=["tactilekit", "tactilekit.*"])
plugins = [
    "tactilekit_plugins" + name[len("plugins") :]
    for name in find_packages(include=["plugins", "plugins.*"])
]
setup(packages=core + plugins)
