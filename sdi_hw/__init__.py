"""sdi-hw: shallow-depth insertion on an ordinary robot cell.

Bottom layer (pure, no devices): ``geometry``, ``mechanics``, ``planner``, ``config``.
Top layer: ``cli`` (the ``sdi`` command) and, later, ``service``.
"""

__version__ = "0.1.0"
