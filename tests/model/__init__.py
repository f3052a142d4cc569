"""Tests of rig_lightning/model."""
