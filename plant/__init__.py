"""Forklift plant physics, plain Python/numpy and no FMI: params (PlantParams, ParameterError) and
model (ForkliftPlantModel, INPUT_NAMES, OUTPUT_NAMES)."""
