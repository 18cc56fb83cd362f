"""What every layer shares: the user-error type and exit codes, recording selection,
where SUMO lives, atomic file writes and track bookkeeping. Imports nothing of the
project above it (numpy and the standard library only)."""
