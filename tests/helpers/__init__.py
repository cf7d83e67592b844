"""What several test files share: random SPH states and the GPU-against-twin checks on them
(sph_twin, dem_twin), the allocation check of a step, loading the host build of the kernels
(emulation), running under mpiexec (mpi), the extreme cases, image comparison, a virtual
screen. The tests import them as ``helpers.NAME`` (tests/ is on the path)."""
