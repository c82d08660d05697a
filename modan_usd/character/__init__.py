"""The in-memory character (paper functions 2, 5, 6, 7): description, builder, Pinocchio model, checks."""
