"""Safety mechanisms, one module each; configured by conf/safety_mechanism/."""
