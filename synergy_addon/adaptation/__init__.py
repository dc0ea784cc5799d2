"""The two adaptation stages: muscle parameters (eq. 7) and C(t) with the activation filter (eq. 8)."""
