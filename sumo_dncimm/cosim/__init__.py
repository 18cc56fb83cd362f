"""Where SUMO is touched: the step hook, the world read from libsumo, replay and free traffic."""
