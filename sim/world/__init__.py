"""The world: arena and start slots (arena), the shared cell and home tables (cells), physics,
proximity sensing and the radio."""
