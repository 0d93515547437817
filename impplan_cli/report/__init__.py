"""Results to tables, figures, HTML and files."""
