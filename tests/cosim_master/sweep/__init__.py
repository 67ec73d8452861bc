"""Tests of cosim_master.sweep."""
