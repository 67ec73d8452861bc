"""Tests of cosim_master.reproduce."""
