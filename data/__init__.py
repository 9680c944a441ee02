"""swarmlog's shipped scenarios and experiment files (package data: `swarmlog.data`)."""
