"""thor_sim package."""
