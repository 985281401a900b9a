"""Robot models: rigid link dynamics, Spong's flexible-joint plant, singular perturbation split."""
from .plant import FlexibleJointPlant, plant_rhs
from .two_link import P_SECTION6, RigidModel, two_link

__all__ = ["FlexibleJointPlant", "plant_rhs", "P_SECTION6", "RigidModel", "two_link"]
