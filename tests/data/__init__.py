"""Tests of rig_lightning/data."""
