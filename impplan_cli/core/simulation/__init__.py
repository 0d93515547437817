"""The scenarios of ``impplan simulate``: the walking reference and its measurement
(:mod:`.walking`), disturbances (:mod:`.disturbances`), the torso error plant (:mod:`.plant`),
and the scenarios built from them (:mod:`.scenarios`, :mod:`.identification_trials`,
:mod:`.coupled_walk`: the full 6x6 inertia).

May import: the other ``core`` folders, :mod:`impplan_cli.naming`, :mod:`impplan_cli.errors`.
"""
