"""Sweeps: many closed-loop runs of a table at once, and the (d, p) map of Fig. 9.

Owns the batch runs of a table (:mod:`.batch`: the batch kernel and the batch
world, classified like the reference engine's runs), the grid sweep with its CSV
and resume (:mod:`.grid`), the local and Dask executors (:mod:`.executors`) and
the outcome map (:mod:`.plot`). May import ``baliza.rules``, ``baliza.fsm``,
``baliza.sim``, ``baliza.verify.results``, ``baliza.verify.closedloop`` and
``baliza.verify.geometry`` (for the verifier's boundary on the map).
"""
