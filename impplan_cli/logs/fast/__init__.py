"""The fast path's container readers: raw message batches from MCAP chunks (:mod:`.mcap`),
ROS 1 chunks (:mod:`.ros1`) and sqlite rows (:mod:`.sqlite`), handed over as batches
(:mod:`.batch`) to the fixed-layout decoder (:mod:`.layout`).

May import: the rest of :mod:`impplan_cli.logs`, :mod:`impplan_cli.errors`, numpy.
"""
