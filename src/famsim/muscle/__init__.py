"""Forces of the muscle itself: Gaylord force, tube stiffness, friction, braid deformation."""
