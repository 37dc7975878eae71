"""A wrist webcam fake: renders the cell's AprilTags from the world and serves MJPEG over HTTP."""
