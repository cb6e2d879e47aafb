"""Scene model, file format, validation, generators and presets."""
from .errors import InputError
from .model import (Camera, Sun, Environment, Material, Checker, Plane, Box, Cylinder,
                    Droplets, Scene, MAX_DROPLETS)

__all__ = ["InputError", "Camera", "Sun", "Environment", "Material", "Checker", "Plane", "Box",
           "Cylinder", "Droplets", "Scene", "MAX_DROPLETS"]
