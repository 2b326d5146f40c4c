"""``rfl commission``: from a rig's bags to a controller trained and judged on that rig.

:mod:`.bags` reads and checks the bags, :mod:`.recipe` the recipe, :mod:`.pipeline` runs the
stages (identification, profile, robust training, Monte-Carlo, certificate, LP bound),
:mod:`.verdict` judges the result and :mod:`rfl_msgs_tools.present.commission_report` writes
the report page (docs/commissioning.md).
"""

__all__ = ["DEFAULT_BUDGET_MIN"]

#: Default budget of ``rfl commission``, minutes (2 shared cores). Here, not in :mod:`.pipeline`:
#: the ``rfl`` parser reads it, and every ``rfl`` start would import the pipeline's scipy.
DEFAULT_BUDGET_MIN = 30.0
