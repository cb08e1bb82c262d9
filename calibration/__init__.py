"""Fitting sensor parameters from frames with force/torque ground truth."""
