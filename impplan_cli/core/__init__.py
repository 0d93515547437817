"""The math, on numpy arrays only: no files, topics or command-line objects."""
