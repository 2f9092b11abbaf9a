"""The on-policy learners and the hook interface their mechanisms use."""
