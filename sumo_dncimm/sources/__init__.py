"""The two sources of the world, side by side; both fill a :class:`~sumo_dncimm.snapshot.Snapshot`.

- :mod:`.recording`: a highD recording (a raw folder of CSV files or the output of
  ``sumo-dncimm import``), all its rows at once (offline).
- :mod:`.sumo`: a running SUMO simulation read through libsumo or TraCI, one step at a
  time (co-simulation).
"""
