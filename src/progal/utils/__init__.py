"""Small shared helpers: atomic I/O, table printing, the render environment."""
