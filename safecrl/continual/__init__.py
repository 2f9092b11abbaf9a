"""Continual mechanisms, one module each; configured by conf/continual_mechanism/."""
