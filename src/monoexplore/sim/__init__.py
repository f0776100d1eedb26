"""The simulated world: MuJoCo scene and camera rendering, AR.Drone-like flight dynamics,
noisy delayed sensors, and the simulated drone. Ground truth is exposed only through
:mod:`monoexplore.sim.truth` for evaluation."""
