"""MODAN for USD viewer and offscreen renderer (installed with the ``[viewer]`` extra)."""
