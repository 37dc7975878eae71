"""Device drivers: each speaks its device's real wire protocol (never imports fakes/)."""
