"""ugm's built-in tasks: ``unfold``, ``hang`` and the ``fold.*`` strategies.

They register in ugm's ``pyproject.toml`` under the entry-point group ``ugm.tasks``, exactly as an
outside package would; this package imports nothing, so selecting one task imports only its
module.
"""
