"""The models on top of the grid: DEM (the sample's ParticleSystem) and SPH (SPHSystem)."""
