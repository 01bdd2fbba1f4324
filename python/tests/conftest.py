"""pytest configuration: the tests import the installed package `lbic` (numpy and pytest
only; no PyTorch)."""
