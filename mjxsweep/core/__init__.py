"""Configs, validation, axes to whole steps, the controller law and the on-device metrics: arrays in, arrays out, no MuJoCo."""
