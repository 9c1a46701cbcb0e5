"""Ground truth: the chassis state types, the truth builder (geodetic integration, the
IMU point, wheel slip) with its saved log, and analytic truth sources for tests."""
