"""Closed-loop fastening: probe, predict, raise, re-align, retry (paper III-C)."""
