"""spaceval: validate space-robot planners and controllers on an underwater robot.

The pipeline (see ``docs/``; conventions in ``docs/conventions.md``)::

    mission file -> spec -> models + platforms -> envelopes -> plan -> map
                 -> control -> sim -> validation -> report
"""

__version__ = "0.1.0"
