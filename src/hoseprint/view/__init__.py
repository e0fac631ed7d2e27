"""What people look at: figures (matplotlib) and, later, the live viewer."""
