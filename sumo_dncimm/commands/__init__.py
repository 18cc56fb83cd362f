"""The commands: each assembles library calls into one job of the command line (evaluate,
ablate, cosim, sweep, train, demo, bench, plot, batch) and writes its outputs, reports and
figures. Nothing below imports from here."""
