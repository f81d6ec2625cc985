"""A MAVLink autopilot as the twin's ``uav`` service (``twin mavlink``): :mod:`.bridge` (the
bridge, its protocol and frames table), :mod:`.frames`, :mod:`.links`, :mod:`.telemetry`."""
