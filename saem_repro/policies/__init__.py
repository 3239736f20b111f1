"""Policies: tabular (memoryless) policies and their one validity check; finite-state controllers."""
